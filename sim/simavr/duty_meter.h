/* Turns the edges of one digital output into duty segments: "from cycle C the pin carried PWM
 * of duty D" (or a constant level). Pure C, no simavr, so it can be tested by replaying edges.
 *
 * A PWM period runs from one rising edge to the next; its duty is high time / period. A level
 * held for at least `steady_cycles` is a constant (duty 0 or 255). A new PWM duty is reported
 * once `confirm_periods` consecutive periods agree (within `tolerance_cycles`), and its segment
 * starts where the waveform first departed from the previous state:
 *   - constant low -> PWM or HIGH: at the first rising edge;
 *   - constant high -> PWM or LOW: at the first falling edge;
 *   - PWM -> other PWM: at the start of the first period that no longer matches;
 *   - PWM -> LOW: where the next rising edge was due (last rise + period), or at the falling edge
 *     if the last pulse was cut short;
 *   - PWM -> HIGH: at the last rising edge.
 * Segments come out in time order per meter, through the callback.
 */
#ifndef SWARMTOUCH_SIM_DUTY_METER_H
#define SWARMTOUCH_SIM_DUTY_METER_H

#include <stdint.h>

typedef struct duty_segment_t {
	uint64_t start_cycle;
	uint32_t high_cycles;   /* 0 for a constant level */
	uint32_t period_cycles; /* 0 for a constant level */
	double duty;            /* 0 .. 255: 255 * high / period, or 0 / 255 for a constant level */
} duty_segment_t;

typedef void (*duty_segment_cb)(void *ctx, int channel, const duty_segment_t *segment);

typedef struct duty_meter_config_t {
	uint32_t steady_cycles;     /* a level held this long is constant, not PWM */
	uint32_t tolerance_cycles;  /* periods whose high and period times agree this well are equal */
	uint32_t confirm_periods;   /* equal periods needed before a new PWM duty is reported */
} duty_meter_config_t;

typedef struct duty_meter_t {
	duty_meter_config_t config;
	int channel;
	duty_segment_cb cb;
	void *ctx;

	int level;
	uint64_t last_edge;

	/* the edges of the period in progress */
	int have_rise, have_fall;
	uint64_t rise, fall;

	/* what was reported last */
	int cur_is_pwm;
	int cur_level;              /* when constant */
	uint32_t cur_high, cur_period;

	/* a PWM duty seen but not yet confirmed */
	uint32_t cand_count, cand_high, cand_period;
	int have_departure;
	uint64_t departure;         /* where the waveform left the reported state */
} duty_meter_t;

/* Start at cycle 0 with the pin at `initial_level`; reports that level as the first segment. */
void duty_meter_init(duty_meter_t *m, int channel, int initial_level, duty_meter_config_t config,
		duty_segment_cb cb, void *ctx);
/* The pin is at `level` from `cycle` on (repeated levels are ignored; cycles never decrease). */
void duty_meter_edge(duty_meter_t *m, uint64_t cycle, int level);
/* The recording ends at `cycle`: report a level that has become constant by then. */
void duty_meter_finish(duty_meter_t *m, uint64_t cycle);

#endif
