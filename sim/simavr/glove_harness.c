/* Runs the glove's real UNO firmware (the ELF that gets flashed) in simavr, feeds it a timed byte
 * script on UART0 at a real baud rate, and records what it does, as JSON lines:
 *
 *   {"type":"uart_ready","cycle":..}          the firmware enabled its UART receiver
 *   {"type":"rx","line":L,"index":i,"byte":b,"cycle":..,"t_us":..}
 *                                             byte i of script line L finished arriving (stop bit)
 *   {"type":"tx","byte":b,"cycle":..,"t_us":..}
 *                                             the firmware wrote b to UDR0 (its start bit goes out)
 *   {"type":"duty","motor":m,"pin":p,"cycle":..,"t_us":..,"duty":d,"high_cycles":h,"period_cycles":T}
 *                                             from this cycle on the pin carries duty d (0..255);
 *                                             h = T = 0 for a constant level
 *   {"type":"edge","motor":m,"cycle":..,"level":l}   raw pin edges (with --edges)
 *   {"type":"call",...} / {"type":"probe",...}       function probes (--probe, --probe-log)
 *   {"type":"warning","message":".."}
 *   {"type":"end","cycle":..,"t_us":..,"wall_s":..,"rx_backlog":n,"stack_bytes":s}
 *                                             s = deepest stack seen (RAMEND - lowest SP)
 *
 * The simulation runs as fast as it can (no real-time pacing); all times are simulated.
 *
 * simavr 1.6 quirks this harness works around (see the comments where it does):
 *   1. Its UART counts a parity bit whether or not parity is enabled (11 bit times for 8N1) and
 *      raises RXC one byte time after a byte is handed in. We pace the wire ourselves at the
 *      sender's baud and hand each byte in when its stop bit ends, with the delay set to one
 *      cycle; the UART's own byte time (used for TX) is corrected to the configured frame.
 *   2. Its UART keeps a 64-byte input FIFO and lets the firmware read a second queued byte at
 *      once; handing bytes in one at a time, only when they are complete, avoids that.
 *   3. Bytes handed in before the firmware sets RXEN0 are silently dropped: we hold the script
 *      until RXEN0 is set.
 *   4. By default it usleep()s whenever the firmware polls UCSR0A and prints TX lines to stdout;
 *      both flags are cleared, and simavr's own log goes to stderr, so stdout is pure JSON.
 *   5. With INTn in its reset state (low-level sense), simavr polls the pin on every cycle while
 *      it is low, even with the interrupt masked: motor pin 3 is INT1, so this cost ~40 % of the
 *      run time. The firmware uses no external interrupt, so strict level polling is turned off.
 *   6. It does not model phase-correct PWM; the firmware uses fast PWM on every timer. Writing
 *      OCRnx or the COM bits mid-period re-arms the timer at once: the pin rises immediately and
 *      the first pulse runs to the next compare match, and turning PWM off can leave a few-us
 *      spike. On silicon a newly connected output waits for the next BOTTOM, so a pulse onset
 *      there can come up to one carrier period (1.024 ms) later than simavr shows.
 */
#include <errno.h>
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <avr_eeprom.h>
#include <avr_extint.h>
#include <avr_ioport.h>
#include <avr_uart.h>
#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_interrupts.h>
#include <sim_irq.h>
#include <sim_regbit.h>

#include "duty_meter.h"
#include "probe.h"
#include "script.h"

#define MAX_PINS 8
#define MAX_PROBES 8

typedef struct harness_t harness_t;

typedef struct pin_watch_t {
	harness_t *h;
	int motor;
	int pin;       /* Arduino UNO pin number */
	duty_meter_t meter;
} pin_watch_t;

typedef struct feeder_t {
	avr_uart_t *uart;
	avr_irq_t *input;
	const script_t *script;
	size_t line, index;      /* next byte to hand in */
	double byte_cycles;      /* sender's byte time: bits_per_byte / baud */
	double wire_free;        /* cycle the sender's last byte ends */
	int pending;             /* the byte at (line, index) is on the wire, ending at wire_free */
	int ready;
	uint64_t ready_cycle;
	unsigned rx_backlog;     /* bytes handed in while the firmware had not read the last one */
} feeder_t;

struct harness_t {
	avr_t *avr;
	FILE *out;
	double cycles_per_us;
	int log_edges;
	int verbosity;
	pin_watch_t pins[MAX_PINS];
	int pin_count;
	probe_t probes[MAX_PROBES];
	int probe_count;
	feeder_t feeder;
	uint64_t isr_cycles;     /* total cycles spent in interrupt handlers */
	uint64_t isr_start;
	int in_isr;
};

static harness_t *g_log_harness; /* simavr's logger callback takes no user pointer */

static double t_us(const harness_t *h, uint64_t cycle)
{
	return cycle / h->cycles_per_us;
}

static void warn(harness_t *h, const char *message)
{
	fprintf(h->out, "{\"type\":\"warning\",\"message\":\"%s\"}\n", message);
}

/* ---------------------------------------------------------------- simavr's own log -> stderr */

static void log_to_stderr(avr_t *avr, const int level, const char *format, va_list ap)
{
	(void)avr;
	int verbosity = g_log_harness ? g_log_harness->verbosity : 0;
	if (level > LOG_WARNING + verbosity)
		return;
	fputs("simavr: ", stderr);
	vfprintf(stderr, format, ap);
}

/* ---------------------------------------------------------------- UART0 */

/* The UART module's state: simavr has no ioctl for the byte timing, so walk the IO module list.
 * The lookup is checked against the IRQ the public ioctl returns, so a layout mismatch between
 * these headers and the library fails loudly instead of writing into the wrong memory. */
static avr_uart_t *find_uart0(avr_t *avr)
{
	avr_irq_t *input = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
	for (avr_io_t *io = avr->io_port; io; io = io->next) {
		if (io->kind && strcmp(io->kind, "uart") == 0) {
			avr_uart_t *u = (avr_uart_t *)io;
			if (u->name == '0' && io->irq == input)
				return u;
		}
	}
	return NULL;
}

/* Quirk 1: recompute the UART's byte time from its registers with the real frame length
 * (start + data + parity only if enabled + stop bits). */
static void uart_fix_byte_time(avr_t *avr, avr_uart_t *u)
{
	static const int data_bits[] = { 5, 6, 7, 8, 8, 8, 8, 9 };
	uint32_t ubrr = avr_regbit_get(avr, u->ubrrl) | (uint32_t)avr_regbit_get(avr, u->ubrrh) << 8;
	int db = data_bits[avr_regbit_get(avr, u->ucsz) | avr_regbit_get(avr, u->ucsz2) << 2];
	int parity = (avr->data[u->r_ucsrc] >> 4 & 3) != 0; /* UPMn1:0 */
	int stop = 1 + avr_regbit_get(avr, u->usbs);
	uint32_t cycles_per_bit = (ubrr + 1) * (avr_regbit_get(avr, u->u2x) ? 8 : 16);
	u->cycles_per_byte = cycles_per_bit * (uint32_t)(1 + db + parity + stop);
}

static void on_tx(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	harness_t *h = param;
	fprintf(h->out, "{\"type\":\"tx\",\"byte\":%u,\"cycle\":%llu,\"t_us\":%.4f}\n", value & 0xFF,
			(unsigned long long)h->avr->cycle, t_us(h, h->avr->cycle));
}

static void hand_in(harness_t *h, uint8_t byte)
{
	feeder_t *f = &h->feeder;
	avr_uart_t *u = f->uart;
	/* The FIFO's helpers are static in simavr; its cursors are public: equal means empty. */
	if (u->input.read != u->input.write)
		f->rx_backlog++;
	uart_fix_byte_time(h->avr, u);
	/* Quirks 1 and 2: the byte is complete now, so let RXC rise on the next cycle. */
	avr_cycle_count_t byte_time = u->cycles_per_byte;
	u->cycles_per_byte = 1;
	avr_raise_irq(f->input, byte);
	u->cycles_per_byte = byte_time;
}

static avr_cycle_count_t feeder_wake(struct avr_t *avr, avr_cycle_count_t when, void *param)
{
	harness_t *h = param;
	feeder_t *f = &h->feeder;
	if (!f->ready) {
		/* Quirk 3: hold everything until RXEN0; poll every 100 us of simulated time. */
		if (!avr_regbit_get(avr, f->uart->rxen))
			return when + (avr_cycle_count_t)(100 * h->cycles_per_us);
		f->ready = 1;
		f->ready_cycle = avr->cycle;
		uart_fix_byte_time(avr, f->uart);
		fprintf(h->out, "{\"type\":\"uart_ready\",\"cycle\":%llu,\"t_us\":%.4f}\n", (unsigned long long)avr->cycle,
				t_us(h, avr->cycle));
		if (f->wire_free < avr->cycle)
			f->wire_free = avr->cycle;
	}
	if (f->pending) {
		const script_line_t *line = &f->script->lines[f->line];
		hand_in(h, line->bytes[f->index]);
		fprintf(h->out, "{\"type\":\"rx\",\"line\":%d,\"index\":%zu,\"byte\":%u,\"cycle\":%llu,\"t_us\":%.4f}\n",
				line->lineno, f->index, line->bytes[f->index], (unsigned long long)avr->cycle,
				t_us(h, avr->cycle));
		f->pending = 0;
		if (++f->index == line->n) {
			f->index = 0;
			f->line++;
		}
	}
	if (f->line >= f->script->count)
		return 0;
	/* The next byte starts when it is due and the wire is free; it is complete a byte time later. */
	const script_line_t *line = &f->script->lines[f->line];
	double start = line->t_ms * 1000.0 * h->cycles_per_us;
	if (f->index == 0 && start < f->ready_cycle) {
		char message[160];
		snprintf(message, sizeof message,
				"script line %d was due before the firmware enabled its UART receiver; it was sent after",
				line->lineno);
		warn(h, message);
	}
	if (start < f->wire_free)
		start = f->wire_free;
	f->wire_free = start + f->byte_cycles;
	f->pending = 1;
	avr_cycle_count_t due = (avr_cycle_count_t)(f->wire_free + 0.5);
	return due > when ? due : when + 1;
}

/* A reset (the watchdog's; simavr's avr_reset) drops every cycle timer and the UART's state:
 * say so, lose the byte that was on the wire, and wait for RXEN0 again before going on. */
static void after_reset(harness_t *h, avr_t *avr, uint32_t uart_flags, size_t lines)
{
	feeder_t *f = &h->feeder;
	fprintf(h->out, "{\"type\":\"reset\",\"cycle\":%llu,\"t_us\":%.4f}\n", (unsigned long long)avr->cycle,
			t_us(h, avr->cycle));
	avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &uart_flags);
	if (f->pending && ++f->index == f->script->lines[f->line].n) {
		f->index = 0;
		f->line++;
	}
	f->pending = 0;
	f->ready = 0;
	avr_cycle_timer_cancel(avr, feeder_wake, h);
	if (f->line < lines)
		avr_cycle_timer_register(avr, 1, feeder_wake, h);
}

/* ---------------------------------------------------------------- motor pins */

static void on_segment(void *ctx, int channel, const duty_segment_t *s)
{
	harness_t *h = ctx;
	fprintf(h->out,
			"{\"type\":\"duty\",\"motor\":%d,\"pin\":%d,\"cycle\":%llu,\"t_us\":%.4f,\"duty\":%.3f,"
			"\"high_cycles\":%u,\"period_cycles\":%u}\n",
			channel, h->pins[channel].pin, (unsigned long long)s->start_cycle, t_us(h, s->start_cycle), s->duty,
			s->high_cycles, s->period_cycles);
}

static void on_pin(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	pin_watch_t *w = param;
	harness_t *h = w->h;
	/* Timer compare outputs and PORT writes both drive this IRQ; only bit 0 is the level. */
	int level = value & 1;
	if (h->log_edges && level != w->meter.level)
		fprintf(h->out, "{\"type\":\"edge\",\"motor\":%d,\"cycle\":%llu,\"level\":%d}\n", w->motor,
				(unsigned long long)h->avr->cycle, level);
	duty_meter_edge(&w->meter, h->avr->cycle, level);
}

/* Arduino UNO (variants/standard) pin numbers to port and bit. */
static int uno_pin(int pin, char *port, int *bit)
{
	if (pin >= 0 && pin <= 7) {
		*port = 'D';
		*bit = pin;
	} else if (pin >= 8 && pin <= 13) {
		*port = 'B';
		*bit = pin - 8;
	} else if (pin >= 14 && pin <= 19) {
		*port = 'C';
		*bit = pin - 14;
	} else {
		return -1;
	}
	return 0;
}

/* ---------------------------------------------------------------- interrupt time */

static void on_interrupt_running(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	harness_t *h = param;
	/* The table-wide IRQ carries the running vector's number, 0 when none runs. */
	if (value && !h->in_isr) {
		h->in_isr = 1;
		h->isr_start = h->avr->cycle;
	} else if (!value && h->in_isr) {
		h->in_isr = 0;
		h->isr_cycles += h->avr->cycle - h->isr_start;
	}
}

/* ---------------------------------------------------------------- replay (no simulation) */

/* Feed "<motor> <cycle> <level>" lines to the duty meters: tests the measurement on its own. */
static int replay_edges(harness_t *h, FILE *in, const char *name, duty_meter_config_t config, uint64_t end_cycle)
{
	for (int i = 0; i < h->pin_count; i++)
		duty_meter_init(&h->pins[i].meter, i, 0, config, on_segment, h);
	char text[256];
	int lineno = 0;
	uint64_t last = 0;
	while (fgets(text, sizeof text, in)) {
		lineno++;
		int motor, level;
		unsigned long long cycle;
		if (text[0] == '#' || text[0] == '\n')
			continue;
		if (sscanf(text, "%d %llu %d", &motor, &cycle, &level) != 3 || motor < 0 || motor >= h->pin_count) {
			fprintf(stderr, "%s:%d: expected '<motor 0..%d> <cycle> <level>'\n", name, lineno, h->pin_count - 1);
			return -1;
		}
		if (cycle < last) {
			fprintf(stderr, "%s:%d: cycles must not decrease\n", name, lineno);
			return -1;
		}
		last = cycle;
		duty_meter_edge(&h->pins[motor].meter, cycle, level);
	}
	if (end_cycle < last)
		end_cycle = last;
	for (int i = 0; i < h->pin_count; i++)
		duty_meter_finish(&h->pins[i].meter, end_cycle);
	fprintf(h->out, "{\"type\":\"end\",\"cycle\":%llu,\"t_us\":%.4f}\n", (unsigned long long)end_cycle,
			t_us(h, end_cycle));
	return 0;
}

/* ---------------------------------------------------------------- EEPROM image */

/* simavr's EEPROM ioctls return -1 even when they succeed, and some versions refuse a SET of
 * the whole EEPROM; GET with no buffer hands out the EEPROM's own memory, which works in all. */
static uint8_t *eeprom_memory(avr_t *avr)
{
	avr_eeprom_desc_t desc = { .ee = NULL, .offset = 0, .size = 0 };
	avr_ioctl(avr, AVR_IOCTL_EEPROM_GET, &desc);
	return desc.ee;
}

/* Power cycles: load the EEPROM from a file before the run, save it after. A missing input
 * file is a blank chip; simavr's blank EEPROM reads 0xFF like a new one. */
static int eeprom_load(avr_t *avr, const char *path)
{
	uint8_t *ee = eeprom_memory(avr);
	FILE *in = fopen(path, "rb");
	if (!in)
		return errno == ENOENT ? 0 : -1;
	if (!ee) {
		fclose(in);
		errno = ENODEV;
		return -1;
	}
	size_t n = fread(ee, 1, avr->e2end + 1u, in);
	int failed = n == 0 && ferror(in);
	fclose(in);
	return failed ? -1 : 0;
}

static int eeprom_save(avr_t *avr, const char *path)
{
	uint8_t *ee = eeprom_memory(avr);
	if (!ee) {
		errno = ENODEV;
		return -1;
	}
	FILE *out = fopen(path, "wb");
	if (!out)
		return -1;
	size_t n = fwrite(ee, 1, avr->e2end + 1u, out);
	return fclose(out) == 0 && n == avr->e2end + 1u ? 0 : -1;
}

/* ---------------------------------------------------------------- main */

static void usage(FILE *to)
{
	fputs("usage: glove_harness --elf FIRMWARE.elf --duration-ms MS --pin N [--pin N ...] [options]\n"
		  "  --script FILE        timed bytes for UART0, lines '<t_ms> <hex bytes>' ('-' = stdin)\n"
		  "  --baud B             the sender's baud rate (default 57600)\n"
		  "  --bits-per-byte N    bits per byte on the wire incl. start/stop (default 10, 8N1)\n"
		  "  --pin N              Arduino UNO pin of the next motor (motor 0, 1, ...)\n"
		  "  --mcu NAME           simavr core (default atmega328p)\n"
		  "  --freq HZ            CPU clock (default 16000000)\n"
		  "  --steady-us US       a level held this long is constant, not PWM (default 3000)\n"
		  "  --tolerance-cycles N periods this close are equal (default 8)\n"
		  "  --confirm-periods N  equal periods before a new duty is reported (default 2)\n"
		  "  --probe NAME=ADDR    cycle statistics around the function at byte address ADDR\n"
		  "  --probe-log NAME=ADDR  the same, plus one line per call\n"
		  "  --edges              also print every pin edge\n"
		  "  --eeprom-in FILE     EEPROM contents at power-up (missing file = blank chip)\n"
		  "  --eeprom-out FILE    write the EEPROM contents here at the end\n"
		  "  --avcc-mv MV         the supply on VCC/AVCC/AREF that the ADC converts against (default 5000)\n"
		  "  --replay-edges FILE  no simulation: run the duty meter on '<motor> <cycle> <level>' lines\n"
		  "  --out FILE           write the JSON lines here instead of stdout\n"
		  "  -v                   more of simavr's own log on stderr\n",
			to);
}

int main(int argc, char **argv)
{
	static const struct option options[] = {
		{ "elf", required_argument, 0, 'e' },
		{ "script", required_argument, 0, 's' },
		{ "duration-ms", required_argument, 0, 'd' },
		{ "baud", required_argument, 0, 'b' },
		{ "bits-per-byte", required_argument, 0, 'B' },
		{ "pin", required_argument, 0, 'p' },
		{ "mcu", required_argument, 0, 'm' },
		{ "freq", required_argument, 0, 'f' },
		{ "steady-us", required_argument, 0, 'S' },
		{ "tolerance-cycles", required_argument, 0, 'T' },
		{ "confirm-periods", required_argument, 0, 'C' },
		{ "probe", required_argument, 0, 'P' },
		{ "probe-log", required_argument, 0, 'L' },
		{ "edges", no_argument, 0, 'E' },
		{ "replay-edges", required_argument, 0, 'R' },
		{ "out", required_argument, 0, 'o' },
		{ "eeprom-in", required_argument, 0, 'i' },
		{ "eeprom-out", required_argument, 0, 'O' },
		{ "avcc-mv", required_argument, 0, 'A' },
		{ "help", no_argument, 0, 'h' },
		{ 0, 0, 0, 0 },
	};
	const char *elf = NULL, *script_path = NULL, *replay = NULL, *out_path = NULL, *mcu = "atmega328p";
	const char *eeprom_in = NULL, *eeprom_out = NULL;
	double duration_ms = -1, baud = 57600, steady_us = 3000;
	unsigned long avcc_mv = 5000;
	int bits_per_byte = 10;
	unsigned long freq = 16000000;
	duty_meter_config_t meter = { 0, 8, 2 };
	static harness_t harness;
	harness_t *h = &harness;
	int c;
	while ((c = getopt_long(argc, argv, "vh", options, NULL)) != -1) {
		switch (c) {
		case 'e': elf = optarg; break;
		case 's': script_path = optarg; break;
		case 'd': duration_ms = atof(optarg); break;
		case 'b': baud = atof(optarg); break;
		case 'B': bits_per_byte = atoi(optarg); break;
		case 'm': mcu = optarg; break;
		case 'f': freq = strtoul(optarg, NULL, 0); break;
		case 'S': steady_us = atof(optarg); break;
		case 'T': meter.tolerance_cycles = (uint32_t)strtoul(optarg, NULL, 0); break;
		case 'C': meter.confirm_periods = (uint32_t)strtoul(optarg, NULL, 0); break;
		case 'E': h->log_edges = 1; break;
		case 'R': replay = optarg; break;
		case 'o': out_path = optarg; break;
		case 'i': eeprom_in = optarg; break;
		case 'O': eeprom_out = optarg; break;
		case 'A': avcc_mv = strtoul(optarg, NULL, 0); break;
		case 'v': h->verbosity++; break;
		case 'p': {
			char port;
			int bit, pin = atoi(optarg);
			if (h->pin_count == MAX_PINS || uno_pin(pin, &port, &bit) < 0) {
				fprintf(stderr, "--pin %s: give up to %d Arduino UNO pins 0..19\n", optarg, MAX_PINS);
				return 2;
			}
			h->pins[h->pin_count].pin = pin;
			h->pins[h->pin_count].motor = h->pin_count;
			h->pins[h->pin_count].h = h;
			h->pin_count++;
			break;
		}
		case 'P':
		case 'L':
			if (h->probe_count == MAX_PROBES) {
				fprintf(stderr, "at most %d probes\n", MAX_PROBES);
				return 2;
			}
			if (probe_parse(&h->probes[h->probe_count], optarg, c == 'L') < 0)
				return 2;
			h->probe_count++;
			break;
		case 'h': usage(stdout); return 0;
		default: usage(stderr); return 2;
		}
	}
	if (optind < argc || (!replay && (!elf || duration_ms < 0)) || h->pin_count == 0 || baud <= 0 ||
			bits_per_byte <= 0 || freq == 0) {
		usage(stderr);
		return 2;
	}
	h->cycles_per_us = freq / 1e6;
	meter.steady_cycles = (uint32_t)(steady_us * h->cycles_per_us);
	h->out = stdout;
	if (out_path && !(h->out = fopen(out_path, "w"))) {
		fprintf(stderr, "cannot write %s: %s\n", out_path, strerror(errno));
		return 2;
	}

	if (replay) {
		FILE *in = strcmp(replay, "-") ? fopen(replay, "r") : stdin;
		if (!in) {
			fprintf(stderr, "cannot read %s: %s\n", replay, strerror(errno));
			return 2;
		}
		uint64_t end = duration_ms > 0 ? (uint64_t)(duration_ms * 1000 * h->cycles_per_us) : 0;
		return replay_edges(h, in, replay, meter, end) < 0 ? 2 : 0;
	}

	script_t script = { 0 };
	if (script_path) {
		FILE *in = strcmp(script_path, "-") ? fopen(script_path, "r") : stdin;
		if (!in) {
			fprintf(stderr, "cannot read %s: %s\n", script_path, strerror(errno));
			return 2;
		}
		int bad = script_read(&script, in, script_path);
		if (in != stdin)
			fclose(in);
		if (bad < 0)
			return 2;
	}

	g_log_harness = h;
	avr_global_logger_set(log_to_stderr);

	elf_firmware_t firmware;
	memset(&firmware, 0, sizeof firmware);
	if (elf_read_firmware(elf, &firmware) != 0) {
		fprintf(stderr, "cannot load %s as an AVR ELF (build it first: make -C firmware/glove uno)\n", elf);
		return 3;
	}
	avr_t *avr = avr_make_mcu_by_name(mcu);
	if (!avr) {
		fprintf(stderr, "simavr has no core named %s\n", mcu);
		return 3;
	}
	avr_init(avr);
	h->avr = avr;
	/* The ELF carries no .mmcu section, so say which chip and clock it was built for. */
	snprintf(firmware.mmcu, sizeof firmware.mmcu, "%s", mcu);
	firmware.frequency = (uint32_t)freq;
	avr_load_firmware(avr, &firmware);
	avr->frequency = (uint32_t)freq;
	/* The ADC's references: the firmware reads the 1.1 V bandgap against AVcc to measure its supply. */
	avr->vcc = avr->avcc = avr->aref = (uint32_t)avcc_mv;
	if (eeprom_in && eeprom_load(avr, eeprom_in) < 0) {
		fprintf(stderr, "cannot load the EEPROM image %s: %s\n", eeprom_in, strerror(errno));
		return 3;
	}
	/* Quirk 5: no per-cycle polling of INT0/INT1 (PD2, PD3) while they are low. */
	avr_extint_set_strict_lvl_trig(avr, 0, 0);
	avr_extint_set_strict_lvl_trig(avr, 1, 0);
	/* Never wait on the wall clock: a sleeping core would otherwise be paced in real time. */
	avr->sleep = avr_callback_sleep_raw;

	avr_uart_t *uart = find_uart0(avr);
	if (!uart) {
		fprintf(stderr, "cannot find simavr's UART0 module: this harness needs simavr 1.6's avr_uart_t layout\n");
		return 3;
	}
	/* Quirk 4: no usleep() on UCSR0A polls, no TX lines echoed to stdout. */
	uint32_t uart_flags = 0;
	avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &uart_flags);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), on_tx, h);
	h->feeder.uart = uart;
	h->feeder.input = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
	h->feeder.script = &script;
	h->feeder.byte_cycles = freq * (double)bits_per_byte / baud;
	if (script.count)
		avr_cycle_timer_register(avr, 1, feeder_wake, h);

	for (int i = 0; i < h->pin_count; i++) {
		char port = 0;
		int bit = 0;
		uno_pin(h->pins[i].pin, &port, &bit);
		avr_irq_t *irq = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(port), bit);
		if (!irq) {
			fprintf(stderr, "simavr has no IRQ for port %c bit %d\n", port, bit);
			return 3;
		}
		duty_meter_init(&h->pins[i].meter, i, 0, meter, on_segment, h);
		avr_irq_register_notify(irq, on_pin, &h->pins[i]);
	}
	avr_irq_t *running = avr_get_interrupt_irq(avr, AVR_INT_ANY);
	if (running)
		avr_irq_register_notify(running + AVR_INT_IRQ_RUNNING, on_interrupt_running, h);
	else if (h->probe_count)
		warn(h, "simavr gives no interrupt IRQ: probe figures without ISRs equal those with them");

	struct timespec wall0, wall1;
	clock_gettime(CLOCK_MONOTONIC, &wall0);
	uint64_t end_cycle = (uint64_t)(duration_ms * 1000 * h->cycles_per_us);
	int status = 0;
	uint16_t lowest_sp = avr->ramend;
	while (avr->cycle < end_cycle) {
		int state = avr_run(avr);
		if (avr->pc == 0 && avr->cycle > 1)
			after_reset(h, avr, uart_flags, script.count);
		if (state == cpu_Done || state == cpu_Crashed) {
			fprintf(h->out, "{\"type\":\"error\",\"message\":\"the firmware %s at cycle %llu, pc 0x%x\"}\n",
					state == cpu_Done ? "stopped (sleep with interrupts off)" : "crashed",
					(unsigned long long)avr->cycle, avr->pc);
			status = 4;
			break;
		}
		for (int i = 0; i < h->probe_count; i++)
			probe_step(&h->probes[i], avr, h->isr_cycles, h->out, h->cycles_per_us);
		uint16_t sp = (uint16_t)(avr->data[R_SPL] | avr->data[R_SPH] << 8);
		/* before the C runtime sets SP up it reads 0; ignore that */
		if (sp && sp < lowest_sp)
			lowest_sp = sp;
	}
	clock_gettime(CLOCK_MONOTONIC, &wall1);

	for (int i = 0; i < h->pin_count; i++)
		duty_meter_finish(&h->pins[i].meter, avr->cycle);
	for (int i = 0; i < h->probe_count; i++)
		probe_report(&h->probes[i], h->out);
	double wall_s = (wall1.tv_sec - wall0.tv_sec) + (wall1.tv_nsec - wall0.tv_nsec) / 1e9;
	fprintf(h->out,
			"{\"type\":\"end\",\"cycle\":%llu,\"t_us\":%.4f,\"wall_s\":%.3f,\"rx_backlog\":%u,\"rx_pending\":%zu,"
			"\"stack_bytes\":%u}\n",
			(unsigned long long)avr->cycle, t_us(h, avr->cycle), wall_s, h->feeder.rx_backlog,
			h->feeder.line < script.count ? script.count - h->feeder.line : 0, (unsigned)(avr->ramend - lowest_sp));
	fflush(h->out);
	script_free(&script);
	if (eeprom_out && eeprom_save(avr, eeprom_out) < 0) {
		fprintf(stderr, "cannot write the EEPROM image %s: %s\n", eeprom_out, strerror(errno));
		return 3;
	}
	return status;
}
