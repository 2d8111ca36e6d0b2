/* Cycle accounting around one firmware function, found by its entry address (from avr-nm):
 * the firmware runs unchanged, the harness watches the program counter after every instruction.
 *
 * Entry: PC reaches the function's first instruction. Return: PC reaches the return address the
 * call pushed, with the stack pointer back where it was before the call. Interrupt service time
 * is tracked separately so that each figure is also available without the ISRs that happened to
 * hit it. Samples per probe:
 *   duration      entry to return
 *   period        entry to the next entry
 *   gap_zero      return with r25:r24 == 0 to the next entry (what the caller did in between)
 *   gap_nonzero   the same after a non-zero return value
 * Each is reported with and without ISR time ("period" only with it).
 */
#ifndef SWARMTOUCH_SIM_PROBE_H
#define SWARMTOUCH_SIM_PROBE_H

#include <stdint.h>
#include <stdio.h>

#include <sim_avr.h>

typedef struct sample_set_t {
	uint32_t *values;
	size_t count, cap;
} sample_set_t;

enum { PROBE_DURATION, PROBE_PERIOD, PROBE_GAP_ZERO, PROBE_GAP_NONZERO, PROBE_SET_COUNT };

typedef struct probe_t {
	char name[64];
	uint32_t addr;        /* byte address of the first instruction */
	int log_calls;        /* also write one JSON line per entry */

	int in_call;
	uint32_t ret_pc;
	uint16_t ret_sp;
	uint64_t entry_cycle, entry_isr;
	int have_entry;
	uint64_t last_entry;
	int have_return, returned_zero;
	uint64_t return_cycle, return_isr;

	sample_set_t with_isr[PROBE_SET_COUNT];
	sample_set_t without_isr[PROBE_SET_COUNT];
} probe_t;

/* Parse "NAME=ADDR" (ADDR in hex or decimal, a byte address as avr-nm prints it). */
int probe_parse(probe_t *p, const char *spec, int log_calls);
/* Call after every instruction; `isr_cycles` is the running total of cycles spent in ISRs. */
void probe_step(probe_t *p, avr_t *avr, uint64_t isr_cycles, FILE *out, double cycles_per_us);
/* Write the statistics as one JSON line and free the samples. */
void probe_report(probe_t *p, FILE *out);

#endif
