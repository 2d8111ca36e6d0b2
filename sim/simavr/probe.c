#include "probe.h"

#include <stdlib.h>
#include <string.h>

static const char *const SET_NAMES[PROBE_SET_COUNT] = { "duration", "period", "gap_zero", "gap_nonzero" };

int probe_parse(probe_t *p, const char *spec, int log_calls)
{
	memset(p, 0, sizeof *p);
	const char *eq = strchr(spec, '=');
	if (!eq || eq == spec || (size_t)(eq - spec) >= sizeof p->name) {
		fprintf(stderr, "--probe %s: expected NAME=ADDR, e.g. available=0x928 (from avr-nm)\n", spec);
		return -1;
	}
	char *end;
	unsigned long addr = strtoul(eq + 1, &end, 0);
	if (*end || end == eq + 1 || (addr & 1)) {
		fprintf(stderr, "--probe %s: ADDR must be an even byte address, e.g. 0x928\n", spec);
		return -1;
	}
	memcpy(p->name, spec, (size_t)(eq - spec));
	p->addr = (uint32_t)addr;
	p->log_calls = log_calls;
	return 0;
}

static void add(sample_set_t *s, uint64_t value)
{
	if (s->count == s->cap) {
		s->cap = s->cap ? s->cap * 2 : 4096;
		s->values = realloc(s->values, s->cap * sizeof *s->values);
	}
	s->values[s->count++] = value > UINT32_MAX ? UINT32_MAX : (uint32_t)value;
}

static void add_pair(probe_t *p, int set, uint64_t cycles, uint64_t isr_cycles)
{
	add(&p->with_isr[set], cycles);
	add(&p->without_isr[set], cycles >= isr_cycles ? cycles - isr_cycles : 0);
}

static uint16_t stack_pointer(const avr_t *avr)
{
	return (uint16_t)(avr->data[R_SPL] | avr->data[R_SPH] << 8);
}

void probe_step(probe_t *p, avr_t *avr, uint64_t isr_cycles, FILE *out, double cycles_per_us)
{
	if (p->in_call) {
		if (avr->pc == p->ret_pc && stack_pointer(avr) == p->ret_sp) {
			p->in_call = 0;
			add_pair(p, PROBE_DURATION, avr->cycle - p->entry_cycle, isr_cycles - p->entry_isr);
			p->have_return = 1;
			p->returned_zero = avr->data[24] == 0 && avr->data[25] == 0;
			p->return_cycle = avr->cycle;
			p->return_isr = isr_cycles;
		}
		return;
	}
	if (avr->pc != p->addr)
		return;
	uint16_t sp = stack_pointer(avr);
	/* CALL pushed the word address of the next instruction: low byte at SP+2, high at SP+1 */
	uint32_t ret_word = (uint32_t)avr->data[sp + 1] << 8 | avr->data[sp + 2];
	p->in_call = 1;
	p->ret_pc = ret_word * 2;
	p->ret_sp = (uint16_t)(sp + 2);
	p->entry_cycle = avr->cycle;
	p->entry_isr = isr_cycles;
	if (p->have_entry)
		add(&p->with_isr[PROBE_PERIOD], avr->cycle - p->last_entry);
	if (p->have_return)
		add_pair(p, p->returned_zero ? PROBE_GAP_ZERO : PROBE_GAP_NONZERO,
				avr->cycle - p->return_cycle, isr_cycles - p->return_isr);
	p->have_entry = 1;
	p->last_entry = avr->cycle;
	if (p->log_calls)
		fprintf(out, "{\"type\":\"call\",\"name\":\"%s\",\"cycle\":%llu,\"t_us\":%.4f}\n", p->name,
				(unsigned long long)avr->cycle, avr->cycle / cycles_per_us);
}

static int compare_u32(const void *a, const void *b)
{
	uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
	return (x > y) - (x < y);
}

static void write_stats(FILE *out, const char *key, sample_set_t *s)
{
	if (!s->count) {
		fprintf(out, "\"%s\":{\"count\":0}", key);
		return;
	}
	qsort(s->values, s->count, sizeof *s->values, compare_u32);
	double sum = 0;
	for (size_t i = 0; i < s->count; i++)
		sum += s->values[i];
	const double quantiles[] = { 0.5, 0.9, 0.99, 0.999 };
	const char *names[] = { "p50", "p90", "p99", "p999" };
	fprintf(out, "\"%s\":{\"count\":%zu,\"min\":%u,\"max\":%u,\"mean\":%.2f", key, s->count, s->values[0],
			s->values[s->count - 1], sum / s->count);
	for (int q = 0; q < 4; q++)
		fprintf(out, ",\"%s\":%u", names[q], s->values[(size_t)(quantiles[q] * (s->count - 1))]);
	fputc('}', out);
}

void probe_report(probe_t *p, FILE *out)
{
	fprintf(out, "{\"type\":\"probe\",\"name\":\"%s\",\"addr\":%u,\"with_isr\":{", p->name, p->addr);
	for (int i = 0; i < PROBE_SET_COUNT; i++) {
		if (i)
			fputc(',', out);
		write_stats(out, SET_NAMES[i], &p->with_isr[i]);
	}
	fputs("},\"without_isr\":{", out);
	int first = 1;
	for (int i = 0; i < PROBE_SET_COUNT; i++) {
		if (i == PROBE_PERIOD)
			continue; /* a period is the rhythm of the calls: only meaningful with the ISRs in it */
		if (!first)
			fputc(',', out);
		first = 0;
		write_stats(out, SET_NAMES[i], &p->without_isr[i]);
	}
	fputs("}}\n", out);
	for (int i = 0; i < PROBE_SET_COUNT; i++) {
		free(p->with_isr[i].values);
		free(p->without_isr[i].values);
	}
}
