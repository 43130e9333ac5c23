/* Runs the ATmega2560 image (build/avr/ultrasonic_ring.elf) on simavr with 12 emulated
 * HC-SR04 sensors on its pins: the AVR HAL (Timer1 clock, pin-change echo capture, UART
 * interrupt) executing on a simulated 16 MHz core.
 *
 * usage: ring_simavr ELF [--seconds S] [--targets LIST] [--out FILE] [--triggers FILE]
 *        ring_simavr ELF --serve stepped|paced
 *
 * The first form has fixed targets and records USART0 to a file (the HAL's test). The
 * second is the board as a node of a bench run (src/hilbench/nodes/simavr_ring.py): every
 * echo is timed from a distance the bench sends when the firmware raises that sensor's
 * trigger, and USART0's bytes go to the bench as the AVR finishes sending each. Lines on
 * stdout (simavr's own messages go to stderr):
 *   T <sensor> <cycle>      the trigger rose; the bench answers with R before the echo is due
 *   U <cycle> <hex>         bytes on the line; the last one's stop bit ended at <cycle>
 *   D <cycle>               (stepped) reached the cycle asked for
 *   X <state> <cycle>       the firmware stopped or crashed
 *   S <key>=<value> ...     figures, at the end
 * and on stdin:
 *   R <sensor> <um>         the range at the trigger in micrometres; -1 nothing in range
 *                           (the module's ~38 ms time-out pulse), -2 no echo pulse at all
 *   A <cycle>               (stepped) run until <cycle>, then answer D
 *   G <ns>                  (paced) CLOCK_MONOTONIC of cycle 0: run at 16 MHz from there
 * End of stdin ends the run. Stepped, the AVR runs only when asked (virtual time); paced,
 * it keeps up with the wall clock and its bytes leave at the AVR's own times.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_cycle_timers.h"
#include "sim_elf.h"
#include "sim_irq.h"
#include "sim_time.h"

#define SENSORS         12
#define NOTHING         (-1)
#define BROKEN          (-2)
#define ECHO_DELAY_US   460u
#define ECHO_TIMEOUT_US 38000u
#define SPEED_OF_SOUND  343u
#define MIN_TRIGGER_US  10u
#define F_CPU_HZ        16000000u
/* Serve mode: distances from the bench. */
#define UM_NOTHING  (-1)
#define UM_NO_PULSE (-2)
#define UM_PENDING  (-3)
/* Paced: the AVR runs at most this far ahead of the wall clock (cycles, 1 ms). */
#define PACED_SLICE_CYCLES 16000u
/* Paced: bytes due within this long of each other leave in one write (cycles, 250 us). */
#define PACED_COALESCE_CYCLES 4000u
#define UDR0_ADDR             0xC6
#define UCSR0A_ADDR           0xC0
#define UBRR0L_ADDR           0xC4
#define UBRR0H_ADDR           0xC5
#define U2X0_BIT              1

typedef struct {
    int index;
    int target_cm;
    avr_irq_t *echo;
    avr_cycle_count_t trigger_rise;
    int trigger_high;
    int echo_busy;
    unsigned triggers;
    unsigned short_triggers;
    long long range_um; /* serve mode: the bench's answer for the latest trigger */
} sensor_model;

/* Serve mode. */
static int serving;
static int paced_mode;
static FILE *proto;
static char line_buf[4096];
static size_t line_len;
static int stdin_eof;
static uint8_t pending_bytes[8192];
static avr_cycle_count_t pending_done[8192];
static size_t pending_n;
static unsigned long long bytes_sent, answers_waited, lines_in;
static int64_t answer_wait_ns; /* wall time the AVR stood still for the bench's answers */
static int64_t monotonic_ns(void);

static avr_t *avr;
static sensor_model sensors[SENSORS];
static uint8_t *uart_out;
static size_t uart_len, uart_cap;
static FILE *trigger_log;

/* Cycles one 8N1 byte takes on USART0 as the firmware set it up (UBRR0, U2X0). */
static avr_cycle_count_t uart_cycles_per_byte(void)
{
    unsigned ubrr = avr->data[UBRR0L_ADDR] | (unsigned)(avr->data[UBRR0H_ADDR] & 0x0F) << 8;
    unsigned per_bit = (avr->data[UCSR0A_ADDR] & (1u << U2X0_BIT)) ? 8u : 16u;
    return (avr_cycle_count_t)10u * per_bit * (ubrr + 1u);
}

static void flush_pending(size_t n);

static void on_uart_byte(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)param;
    if (serving) {
        /* simavr hands the byte over when UDR0 is written; it is on the line until one
         * byte time later, when the next one may start. */
        if (pending_n == sizeof pending_bytes) {
            flush_pending(pending_n);
        }
        avr_cycle_count_t start = avr->cycle;
        if (pending_n > 0 && pending_done[pending_n - 1] > start) {
            start = pending_done[pending_n - 1];
        }
        pending_bytes[pending_n] = (uint8_t)value;
        pending_done[pending_n] = start + uart_cycles_per_byte();
        pending_n++;
        return;
    }
    if (uart_len == uart_cap) {
        uart_cap = uart_cap ? uart_cap * 2 : 65536;
        uart_out = realloc(uart_out, uart_cap);
        if (uart_out == NULL) {
            abort();
        }
    }
    uart_out[uart_len++] = (uint8_t)value;
}

/* Serve mode: the first n pending bytes go to the bench as one U line. */
static void flush_pending(size_t n)
{
    if (n == 0) {
        return;
    }
    fprintf(proto, "U %" PRIu64 " ", (uint64_t)pending_done[n - 1]);
    for (size_t i = 0; i < n; i++) {
        fprintf(proto, "%02x", pending_bytes[i]);
    }
    fputc('\n', proto);
    bytes_sent += n;
    memmove(pending_bytes, pending_bytes + n, pending_n - n);
    memmove(pending_done, pending_done + n, (pending_n - n) * sizeof pending_done[0]);
    pending_n -= n;
}

static void handle_line(const char *line, avr_cycle_count_t *target, int64_t *zero_ns);

/* Reads what is on stdin; blocks for one line when `wait` is set. Returns 0 at its end. */
static int read_commands(int wait, avr_cycle_count_t *target, int64_t *zero_ns)
{
    for (;;) {
        char *nl = memchr(line_buf, '\n', line_len);
        if (nl != NULL) {
            *nl = '\0';
            handle_line(line_buf, target, zero_ns);
            size_t used = (size_t)(nl - line_buf) + 1;
            memmove(line_buf, line_buf + used, line_len - used);
            line_len -= used;
            lines_in++;
            wait = 0;
            continue;
        }
        if (stdin_eof) {
            return 0;
        }
        struct pollfd p = { .fd = 0, .events = POLLIN };
        if (poll(&p, 1, wait ? -1 : 0) <= 0) {
            return 1;
        }
        if (line_len == sizeof line_buf) {
            fprintf(stderr, "ring_simavr: a command line longer than %zu bytes\n", sizeof line_buf);
            exit(2);
        }
        ssize_t got = read(0, line_buf + line_len, sizeof line_buf - line_len);
        if (got <= 0) {
            stdin_eof = 1;
            return 0;
        }
        line_len += (size_t)got;
    }
}

static avr_cycle_count_t serve_target;
static int64_t serve_zero_ns = -1;

static void handle_line(const char *line, avr_cycle_count_t *target, int64_t *zero_ns)
{
    int sensor = 0;
    long long value = 0;
    unsigned long long cycle = 0;
    if (sscanf(line, "R %d %lld", &sensor, &value) == 2 && sensor >= 0 && sensor < SENSORS) {
        sensors[sensor].range_um = value;
    } else if (sscanf(line, "A %llu", &cycle) == 1) {
        *target = (avr_cycle_count_t)cycle;
    } else if (sscanf(line, "G %lld", &value) == 1) {
        *zero_ns = value;
    } else {
        fprintf(stderr, "ring_simavr: unknown command '%s'\n", line);
        exit(2);
    }
}

static avr_cycle_count_t echo_fall(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a;
    (void)when;
    sensor_model *s = param;
    avr_raise_irq(s->echo, 0);
    s->echo_busy = 0;
    return 0;
}

static avr_cycle_count_t echo_rise(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)when;
    sensor_model *s = param;
    if (serving) {
        /* The bench answers every trigger; the echo cannot start before it has. */
        if (s->range_um == UM_PENDING) {
            fflush(proto);
            answers_waited++;
            int64_t t0 = monotonic_ns();
            while (s->range_um == UM_PENDING) {
                if (!read_commands(1, &serve_target, &serve_zero_ns)) {
                    /* The bench has gone: no echo; the run loop ends on stdin's end. */
                    s->range_um = UM_NO_PULSE;
                }
            }
            answer_wait_ns += monotonic_ns() - t0;
        }
        if (s->range_um == UM_NO_PULSE) {
            s->echo_busy = 0;
            return 0;
        }
        avr_raise_irq(s->echo, 1);
        /* Round trip at the speed of sound: um * 2 / 343 us, 16 cycles a microsecond. */
        avr_cycle_count_t width =
            s->range_um >= 0
                ? (avr_cycle_count_t)((s->range_um * 2 * 16 + SPEED_OF_SOUND / 2) / SPEED_OF_SOUND)
                : avr_usec_to_cycles(a, ECHO_TIMEOUT_US);
        avr_cycle_timer_register(a, width > 0 ? width : 1, echo_fall, s);
        return 0;
    }
    avr_raise_irq(s->echo, 1);
    uint32_t width = s->target_cm >= 0
                         ? ((uint32_t)s->target_cm * 20000u + SPEED_OF_SOUND / 2) / SPEED_OF_SOUND
                         : ECHO_TIMEOUT_US;
    avr_cycle_timer_register_usec(a, width, echo_fall, s);
    return 0;
}

/* The trigger pin changed: an HC-SR04 pings on the falling edge of a >= 10 us pulse. */
static void on_trigger(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    sensor_model *s = param;
    if (value && !s->trigger_high) {
        s->trigger_high = 1;
        s->trigger_rise = avr->cycle;
        if (serving && !s->echo_busy) {
            s->range_um = UM_PENDING;
            fprintf(proto, "T %d %" PRIu64 "\n", s->index, (uint64_t)avr->cycle);
            if (paced_mode) {
                fflush(proto); /* the bench works on it while the AVR goes on */
            }
        }
        return;
    }
    if (value || !s->trigger_high) {
        return;
    }
    s->trigger_high = 0;
    uint64_t high_us = avr_cycles_to_usec(avr, avr->cycle - s->trigger_rise);
    if (high_us < MIN_TRIGGER_US) {
        s->short_triggers++;
        return;
    }
    s->triggers++;
    if (trigger_log != NULL) {
        fprintf(trigger_log, "%llu %d\n",
                (unsigned long long)avr_cycles_to_usec(avr, s->trigger_rise), s->index);
    }
    if (s->target_cm == BROKEN || s->echo_busy) {
        return; /* a real module ignores triggers while its echo line is high */
    }
    s->echo_busy = 1;
    avr_cycle_timer_register_usec(avr, ECHO_DELAY_US, echo_rise, s);
}

static int parse_targets(const char *text)
{
    char buf[512];
    if (strlen(text) >= sizeof buf) {
        fprintf(stderr, "ring_simavr: --targets: list too long\n");
        return -1;
    }
    strcpy(buf, text);
    int i = 0;
    for (char *tok = strtok(buf, ","); tok != NULL; tok = strtok(NULL, ","), i++) {
        if (i >= SENSORS) {
            fprintf(stderr, "ring_simavr: --targets: more than %d values\n", SENSORS);
            return -1;
        }
        char *end = NULL;
        long cm = strtol(tok, &end, 10);
        if (strcmp(tok, "none") == 0) {
            sensors[i].target_cm = NOTHING;
        } else if (strcmp(tok, "broken") == 0) {
            sensors[i].target_cm = BROKEN;
        } else if (end != tok && *end == '\0' && cm >= 0 && cm <= 10000) {
            sensors[i].target_cm = (int)cm;
        } else {
            fprintf(stderr,
                    "ring_simavr: --targets: value %d ('%s') must be cm 0..10000, "
                    "'none' or 'broken'\n",
                    i, tok);
            return -1;
        }
    }
    return 0;
}

static int64_t monotonic_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
}

static int64_t cycle_ns(avr_cycle_count_t cycle)
{
    return (int64_t)(cycle / F_CPU_HZ) * 1000000000 +
           (int64_t)((cycle % F_CPU_HZ) * 1000000000u / F_CPU_HZ);
}

static void sleep_until_ns(int64_t when)
{
    struct timespec ts = { .tv_sec = when / 1000000000, .tv_nsec = when % 1000000000 };
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR) {
    }
}

/* Runs until `until` or the firmware stops; returns simavr's state. */
static int run_until(avr_cycle_count_t until)
{
    int state = cpu_Running;
    while (avr->cycle < until && state != cpu_Done && state != cpu_Crashed) {
        state = avr_run(avr);
    }
    return state;
}

static size_t bytes_done_by(avr_cycle_count_t cycle)
{
    size_t n = 0;
    while (n < pending_n && pending_done[n] <= cycle) {
        n++;
    }
    return n;
}

static double cpu_seconds(void)
{
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    return (double)ru.ru_utime.tv_sec + ru.ru_utime.tv_usec / 1e6 + (double)ru.ru_stime.tv_sec +
           ru.ru_stime.tv_usec / 1e6;
}

/* The board as a node of a bench run (see the top of the file). */
static int serve(int paced)
{
    paced_mode = paced;
    int state = cpu_Running;
    int64_t wall0 = monotonic_ns();
    int64_t max_lag_ns = 0, lag_sum_ns = 0;
    unsigned long long slices = 0, late_slices = 0;
    if (paced) {
        while (serve_zero_ns < 0) {
            if (!read_commands(1, &serve_target, &serve_zero_ns)) {
                goto done;
            }
        }
        wall0 = serve_zero_ns;
        for (;;) {
            avr_cycle_count_t slice_end = avr->cycle + PACED_SLICE_CYCLES;
            state = run_until(slice_end);
            if (state == cpu_Done || state == cpu_Crashed) {
                break;
            }
            /* Each byte leaves when its stop bit ends on the AVR's clock. */
            while (pending_n > 0) {
                avr_cycle_count_t due = pending_done[0];
                sleep_until_ns(serve_zero_ns + cycle_ns(due));
                flush_pending(bytes_done_by(due + PACED_COALESCE_CYCLES));
                fflush(proto);
            }
            fflush(proto);
            int64_t lag = monotonic_ns() - (serve_zero_ns + cycle_ns(avr->cycle));
            slices++;
            if (lag > 0) {
                late_slices++;
                lag_sum_ns += lag;
                if (lag > max_lag_ns) {
                    max_lag_ns = lag;
                }
            } else {
                sleep_until_ns(serve_zero_ns + cycle_ns(avr->cycle));
            }
            if (!read_commands(0, &serve_target, &serve_zero_ns)) {
                break;
            }
        }
    } else {
        for (;;) {
            if (!read_commands(1, &serve_target, &serve_zero_ns)) {
                break;
            }
            state = run_until(serve_target);
            if (state == cpu_Done || state == cpu_Crashed) {
                break;
            }
            flush_pending(bytes_done_by(serve_target));
            fprintf(proto, "D %" PRIu64 "\n", (uint64_t)serve_target);
            fflush(proto);
        }
    }
done:
    if (state == cpu_Done || state == cpu_Crashed) {
        fprintf(proto, "X %d %" PRIu64 "\n", state, (uint64_t)avr->cycle);
    }
    {
        double wall_s = (double)(monotonic_ns() - wall0) / 1e9;
        fprintf(proto,
                "S cycles=%" PRIu64 " wall_s=%.6f cpu_s=%.6f bytes=%llu answers_waited=%llu "
                "answer_wait_s=%.6f slices=%llu late_slices=%llu max_lag_us=%.1f mean_lag_us=%.1f "
                "cycles_per_byte=%" PRIu64 "\n",
                (uint64_t)avr->cycle, wall_s, cpu_seconds(), bytes_sent, answers_waited,
                answer_wait_ns / 1e9, slices, late_slices, max_lag_ns / 1e3,
                late_slices ? lag_sum_ns / 1e3 / late_slices : 0.0,
                (uint64_t)uart_cycles_per_byte());
    }
    fflush(proto);
    return state == cpu_Crashed ? 1 : 0;
}

int main(int argc, char **argv)
{
    if (argc < 2 || argv[1][0] == '-') {
        fprintf(stderr, "usage: ring_simavr ELF [--seconds S] [--targets LIST] [--out FILE] "
                        "[--triggers FILE]\n");
        return 2;
    }
    const char *elf_path = argv[1];
    double seconds = 1.0;
    const char *out_path = NULL, *targets = NULL, *trigger_path = NULL, *serve_mode = NULL;
    for (int i = 2; i < argc; i += 2) {
        if (i + 1 >= argc) {
            fprintf(stderr, "ring_simavr: %s needs a value\n", argv[i]);
            return 2;
        }
        if (strcmp(argv[i], "--seconds") == 0) {
            char *end = NULL;
            seconds = strtod(argv[i + 1], &end);
            if (end == argv[i + 1] || *end != '\0' || seconds <= 0.0 || seconds > 600.0) {
                fprintf(stderr, "ring_simavr: --seconds: '%s' must be in (0, 600]\n", argv[i + 1]);
                return 2;
            }
        } else if (strcmp(argv[i], "--targets") == 0) {
            targets = argv[i + 1];
        } else if (strcmp(argv[i], "--out") == 0) {
            out_path = argv[i + 1];
        } else if (strcmp(argv[i], "--triggers") == 0) {
            trigger_path = argv[i + 1];
        } else if (strcmp(argv[i], "--serve") == 0) {
            serve_mode = argv[i + 1];
            if (strcmp(serve_mode, "stepped") != 0 && strcmp(serve_mode, "paced") != 0) {
                fprintf(stderr, "ring_simavr: --serve: '%s' must be stepped or paced\n",
                        serve_mode);
                return 2;
            }
        } else {
            fprintf(stderr, "ring_simavr: unknown option %s\n", argv[i]);
            return 2;
        }
    }
    for (int i = 0; i < SENSORS; i++) {
        sensors[i].index = i;
        sensors[i].target_cm = NOTHING;
    }
    if (targets != NULL && parse_targets(targets) != 0) {
        return 2;
    }

    if (serve_mode != NULL) {
        /* The protocol owns stdout; simavr prints its own messages there too. */
        int fd = dup(1);
        if (fd < 0 || (proto = fdopen(fd, "w")) == NULL || dup2(2, 1) < 0) {
            fprintf(stderr, "ring_simavr: cannot set up stdout: %s\n", strerror(errno));
            return 2;
        }
        setvbuf(proto, NULL, _IOFBF, 1 << 16);
        serving = 1;
    }

    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf_path, &fw) != 0) {
        fprintf(stderr, "ring_simavr: cannot read firmware %s\n", elf_path);
        return 2;
    }
    strcpy(fw.mmcu, "atmega2560");
    fw.frequency = 16000000;
    avr = avr_make_mcu_by_name(fw.mmcu);
    if (avr == NULL) {
        fprintf(stderr, "ring_simavr: simavr has no atmega2560 core\n");
        return 2;
    }
    avr_init(avr);
    avr_load_firmware(avr, &fw);
    avr->log = LOG_WARNING;

    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(uint32_t)(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            on_uart_byte, NULL);

    /* The wiring of src/hal_avr.c. */
    for (int i = 0; i < SENSORS; i++) {
        char trig_port = i < 8 ? 'A' : 'C';
        char echo_port = i < 8 ? 'B' : 'D';
        int bit = i % 8;
        avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(trig_port), bit),
                                on_trigger, &sensors[i]);
        sensors[i].echo = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(echo_port), bit);
    }
    if (trigger_path != NULL && (trigger_log = fopen(trigger_path, "w")) == NULL) {
        fprintf(stderr, "ring_simavr: --triggers: cannot open %s: %s\n", trigger_path,
                strerror(errno));
        return 2;
    }

    if (serving) {
        return serve(strcmp(serve_mode, "paced") == 0);
    }

    avr_cycle_count_t end = avr_usec_to_cycles(avr, (uint32_t)(seconds * 1e6));
    int state = cpu_Running;
    while (state != cpu_Done && state != cpu_Crashed && avr->cycle < end) {
        state = avr_run(avr);
    }
    if (trigger_log != NULL) {
        fclose(trigger_log);
    }
    if (state == cpu_Crashed || state == cpu_Done) {
        fprintf(stderr, "ring_simavr: the firmware stopped (state %d) at %.6f s\n", state,
                (double)avr->cycle / 16e6);
        return 1;
    }

    FILE *out = out_path != NULL ? fopen(out_path, "wb") : stdout;
    if (out == NULL) {
        fprintf(stderr, "ring_simavr: --out: cannot open %s: %s\n", out_path, strerror(errno));
        return 2;
    }
    if (uart_len > 0 && fwrite(uart_out, 1, uart_len, out) != uart_len) {
        fprintf(stderr, "ring_simavr: write failed\n");
        return 1;
    }
    if (out != stdout) {
        fclose(out);
    }
    unsigned triggers = 0, short_triggers = 0;
    for (int i = 0; i < SENSORS; i++) {
        triggers += sensors[i].triggers;
        short_triggers += sensors[i].short_triggers;
    }
    fprintf(stderr,
            "ring_simavr: %.3f s on a simulated atmega2560, %zu UART bytes, %u sensor "
            "triggers, %u too-short trigger pulses\n",
            (double)avr->cycle / 16e6, uart_len, triggers, short_triggers);
    free(uart_out);
    return 0;
}
