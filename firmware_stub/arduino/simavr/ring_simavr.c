/* Runs the ATmega2560 image (build/avr/ultrasonic_ring.elf) on simavr with 12 emulated
 * HC-SR04 sensors on its pins and records what it sends on USART0: the AVR HAL (Timer1
 * clock, pin-change echo capture, UART interrupt) executing on a simulated 16 MHz core.
 *
 * usage: ring_simavr ELF [--seconds S] [--targets LIST] [--out FILE] [--triggers FILE]
 */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_cycle_timers.h"
#include "sim_elf.h"
#include "sim_irq.h"
#include "sim_time.h"

#define SENSORS 12
#define NOTHING (-1)
#define BROKEN (-2)
#define ECHO_DELAY_US 460u
#define ECHO_TIMEOUT_US 38000u
#define SPEED_OF_SOUND 343u
#define MIN_TRIGGER_US 10u

typedef struct {
    int index;
    int target_cm;
    avr_irq_t *echo;
    avr_cycle_count_t trigger_rise;
    int trigger_high;
    int echo_busy;
    unsigned triggers;
    unsigned short_triggers;
} sensor_model;

static avr_t *avr;
static sensor_model sensors[SENSORS];
static uint8_t *uart_out;
static size_t uart_len, uart_cap;
static FILE *trigger_log;

static void on_uart_byte(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)param;
    if (uart_len == uart_cap) {
        uart_cap = uart_cap ? uart_cap * 2 : 65536;
        uart_out = realloc(uart_out, uart_cap);
        if (uart_out == NULL) {
            abort();
        }
    }
    uart_out[uart_len++] = (uint8_t)value;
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
            fprintf(stderr, "ring_simavr: --targets: value %d ('%s') must be cm 0..10000, "
                            "'none' or 'broken'\n", i, tok);
            return -1;
        }
    }
    return 0;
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
    const char *out_path = NULL, *targets = NULL, *trigger_path = NULL;
    for (int i = 2; i < argc; i += 2) {
        if (i + 1 >= argc) {
            fprintf(stderr, "ring_simavr: %s needs a value\n", argv[i]);
            return 2;
        }
        if (strcmp(argv[i], "--seconds") == 0) {
            char *end = NULL;
            seconds = strtod(argv[i + 1], &end);
            if (end == argv[i + 1] || *end != '\0' || seconds <= 0.0 || seconds > 600.0) {
                fprintf(stderr, "ring_simavr: --seconds: '%s' must be in (0, 600]\n",
                        argv[i + 1]);
                return 2;
            }
        } else if (strcmp(argv[i], "--targets") == 0) {
            targets = argv[i + 1];
        } else if (strcmp(argv[i], "--out") == 0) {
            out_path = argv[i + 1];
        } else if (strcmp(argv[i], "--triggers") == 0) {
            trigger_path = argv[i + 1];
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
