#include "script.h"

#include <ctype.h>
#include <stdlib.h>
#include <string.h>

static int hex_value(int c)
{
	if (c >= '0' && c <= '9')
		return c - '0';
	c = tolower(c);
	if (c >= 'a' && c <= 'f')
		return c - 'a' + 10;
	return -1;
}

static int parse_line(script_line_t *out, char *text, const char *name, int lineno)
{
	char *end;
	double t_ms = strtod(text, &end);
	if (end == text || !(t_ms >= 0)) {
		fprintf(stderr, "%s:%d: expected '<t_ms> <hex bytes>', the time is missing or negative\n", name, lineno);
		return -1;
	}
	size_t cap = strlen(end) / 2 + 1, n = 0;
	uint8_t *bytes = malloc(cap);
	int high = -1;
	for (char *p = end; *p; p++) {
		if (isspace((unsigned char)*p))
			continue;
		int v = hex_value((unsigned char)*p);
		if (v < 0) {
			fprintf(stderr, "%s:%d: '%c' is not a hex digit\n", name, lineno, *p);
			free(bytes);
			return -1;
		}
		if (high < 0) {
			high = v;
		} else {
			bytes[n++] = (uint8_t)(high << 4 | v);
			high = -1;
		}
	}
	if (high >= 0) {
		fprintf(stderr, "%s:%d: odd number of hex digits\n", name, lineno);
		free(bytes);
		return -1;
	}
	if (n == 0) {
		fprintf(stderr, "%s:%d: no bytes to send\n", name, lineno);
		free(bytes);
		return -1;
	}
	out->t_ms = t_ms;
	out->bytes = bytes;
	out->n = n;
	out->lineno = lineno;
	return 0;
}

int script_read(script_t *s, FILE *in, const char *name)
{
	size_t cap = 0;
	char *text = NULL;
	size_t text_cap = 0;
	int lineno = 0;
	s->lines = NULL;
	s->count = 0;
	while (getline(&text, &text_cap, in) >= 0) {
		lineno++;
		char *p = text;
		while (isspace((unsigned char)*p))
			p++;
		if (*p == 0 || *p == '#')
			continue;
		if (s->count == cap) {
			cap = cap ? cap * 2 : 64;
			s->lines = realloc(s->lines, cap * sizeof *s->lines);
		}
		script_line_t *line = &s->lines[s->count];
		if (parse_line(line, p, name, lineno) < 0)
			goto fail;
		if (s->count && line->t_ms < s->lines[s->count - 1].t_ms) {
			fprintf(stderr, "%s:%d: time %.3f ms is earlier than the line before (%.3f ms); sort the script\n",
					name, lineno, line->t_ms, s->lines[s->count - 1].t_ms);
			free(line->bytes);
			goto fail;
		}
		s->count++;
	}
	free(text);
	return 0;
fail:
	free(text);
	script_free(s);
	return -1;
}

void script_free(script_t *s)
{
	for (size_t i = 0; i < s->count; i++)
		free(s->lines[i].bytes);
	free(s->lines);
	s->lines = NULL;
	s->count = 0;
}
