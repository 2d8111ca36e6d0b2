#include "duty_meter.h"

#include <string.h>

static int same(uint32_t a, uint32_t b, uint32_t tolerance)
{
	return (a > b ? a - b : b - a) <= tolerance;
}

static void report(duty_meter_t *m, uint64_t start, uint32_t high, uint32_t period, double duty)
{
	duty_segment_t s = { start, high, period, duty };
	m->cb(m->ctx, m->channel, &s);
}

static void report_constant(duty_meter_t *m, uint64_t start, int level)
{
	if (!m->cur_is_pwm && m->cur_level == level)
		return;
	m->cur_is_pwm = 0;
	m->cur_level = level;
	report(m, start, 0, 0, level ? 255.0 : 0.0);
}

static void report_pwm(duty_meter_t *m, uint64_t start, uint32_t high, uint32_t period)
{
	m->cur_is_pwm = 1;
	m->cur_high = high;
	m->cur_period = period;
	report(m, start, high, period, 255.0 * high / period);
}

static void forget_period(duty_meter_t *m)
{
	m->have_rise = m->have_fall = 0;
	m->cand_count = 0;
	m->have_departure = 0;
}

static void depart(duty_meter_t *m, uint64_t cycle)
{
	if (!m->have_departure) {
		m->have_departure = 1;
		m->departure = cycle;
	}
}

/* The level has been held since last_edge for at least steady_cycles: it is a constant. */
static void settle(duty_meter_t *m)
{
	uint64_t start = m->last_edge;
	if (m->level == 0 && m->have_rise && m->have_fall) {
		/* The PWM that just stopped: its last pulse was whole if it matches the duty in force
		 * (confirmed or still a candidate); then the drive lasted until the next rise was due. */
		int pending = m->cand_count > 0;
		uint32_t high = pending ? m->cand_high : m->cur_high;
		uint32_t period = pending ? m->cand_period : m->cur_period;
		if ((pending || m->cur_is_pwm) && same((uint32_t)(m->fall - m->rise), high, m->config.tolerance_cycles))
			start = m->rise + period;
	}
	report_constant(m, start, m->level);
	forget_period(m);
}

static void period_done(duty_meter_t *m, uint64_t start, uint32_t high, uint32_t period)
{
	uint32_t tol = m->config.tolerance_cycles;
	if (m->cur_is_pwm && same(high, m->cur_high, tol) && same(period, m->cur_period, tol)) {
		/* back in step: a lone odd period (shorter than confirm_periods) was a glitch */
		m->cand_count = 0;
		m->have_departure = 0;
		return;
	}
	depart(m, start);
	if (m->cand_count && same(high, m->cand_high, tol) && same(period, m->cand_period, tol)) {
		m->cand_count++;
	} else {
		m->cand_high = high;
		m->cand_period = period;
		m->cand_count = 1;
	}
	if (m->cand_count >= m->config.confirm_periods) {
		report_pwm(m, m->departure, m->cand_high, m->cand_period);
		m->cand_count = 0;
		m->have_departure = 0;
	}
}

void duty_meter_init(duty_meter_t *m, int channel, int initial_level, duty_meter_config_t config,
		duty_segment_cb cb, void *ctx)
{
	memset(m, 0, sizeof *m);
	if (config.confirm_periods == 0)
		config.confirm_periods = 1;
	m->config = config;
	m->channel = channel;
	m->cb = cb;
	m->ctx = ctx;
	m->level = initial_level ? 1 : 0;
	m->cur_level = !m->level; /* so that the first report below goes out */
	report_constant(m, 0, m->level);
}

void duty_meter_edge(duty_meter_t *m, uint64_t cycle, int level)
{
	level = level ? 1 : 0;
	if (level == m->level)
		return;
	if (cycle - m->last_edge >= m->config.steady_cycles)
		settle(m);
	m->level = level;
	m->last_edge = cycle;
	if (level) {
		if (m->have_rise && m->have_fall)
			period_done(m, m->rise, (uint32_t)(m->fall - m->rise), (uint32_t)(cycle - m->rise));
		else
			depart(m, cycle); /* first rise after a constant low */
		m->rise = cycle;
		m->have_rise = 1;
		m->have_fall = 0;
	} else {
		if (!m->have_rise)
			depart(m, cycle); /* first fall after a constant high */
		m->fall = cycle;
		m->have_fall = 1;
	}
}

void duty_meter_finish(duty_meter_t *m, uint64_t cycle)
{
	if (cycle - m->last_edge >= m->config.steady_cycles)
		settle(m);
}
