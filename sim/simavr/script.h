/* The timed byte script the harness feeds into UART0. One line per transmission:
 *     <t_ms> <hex bytes>
 * t_ms is when the first start bit may go on the wire (decimal, fractions allowed); the bytes are
 * hex pairs, spaces optional. Blank lines and lines starting with '#' are ignored. Times must not
 * decrease; a transmission that is due while the previous one is still on the wire follows it
 * back to back, as a real UART would send it.
 */
#ifndef SWARMTOUCH_SIM_SCRIPT_H
#define SWARMTOUCH_SIM_SCRIPT_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

typedef struct script_line_t {
	double t_ms;
	uint8_t *bytes;
	size_t n;
	int lineno;  /* in the script file, for messages and for the output records */
} script_line_t;

typedef struct script_t {
	script_line_t *lines;
	size_t count;
} script_t;

/* Parse `in`; on error, print "NAME:LINE: what is wrong" to stderr and return -1. */
int script_read(script_t *s, FILE *in, const char *name);
void script_free(script_t *s);

#endif
