/* Runs the ring application on the simulated HAL and writes the serial stream it produces,
 * so the board's output can be checked by other parsers (tests/firmware/test_arduino_ring.py). */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "hal_sim.h"
#include "ring_app.h"
#include "ring_hal.h"

static void usage(FILE *to)
{
    fprintf(to,
            "usage: ring_sim [--seconds S] [--targets LIST] [--start-us N] [--step-us N]\n"
            "                [--baud N] [--out FILE]\n"
            "  --seconds S    simulated time to run (default 1.0)\n"
            "  --targets LIST comma-separated per-sensor targets: a distance in cm, 'none'\n"
            "                 (nothing in range) or 'broken' (no echo pulse); default all none\n"
            "  --start-us N   initial microsecond clock, to exercise its wrap (default 0)\n"
            "  --step-us N    simulated main-loop period (default 20)\n"
            "  --baud N       UART baud rate (default %lu)\n"
            "  --out FILE     where the stream goes (default stdout)\n",
            (unsigned long)RING_BAUD);
}

static int parse_u32(const char *flag, const char *text, unsigned long *out)
{
    char *end = NULL;
    errno = 0;
    unsigned long v = strtoul(text, &end, 0);
    if (errno != 0 || end == text || *end != '\0' || v > 0xFFFFFFFFul) {
        fprintf(stderr, "ring_sim: %s: '%s' is not an unsigned 32-bit integer\n", flag, text);
        return -1;
    }
    *out = v;
    return 0;
}

static int parse_targets(const char *text)
{
    char buf[512];
    if (strlen(text) >= sizeof buf) {
        fprintf(stderr, "ring_sim: --targets: list too long\n");
        return -1;
    }
    strcpy(buf, text);
    int i = 0;
    for (char *tok = strtok(buf, ","); tok != NULL; tok = strtok(NULL, ","), i++) {
        if (i >= RING_SENSOR_COUNT) {
            fprintf(stderr, "ring_sim: --targets: more than %d values\n", RING_SENSOR_COUNT);
            return -1;
        }
        if (strcmp(tok, "none") == 0) {
            sim_set_target_cm((uint8_t)i, SIM_NOTHING);
        } else if (strcmp(tok, "broken") == 0) {
            sim_set_target_cm((uint8_t)i, SIM_BROKEN);
        } else {
            unsigned long cm = 0;
            if (parse_u32("--targets", tok, &cm) != 0 || cm > 10000) {
                fprintf(stderr,
                        "ring_sim: --targets: value %d ('%s') must be cm 0..10000, "
                        "'none' or 'broken'\n",
                        i, tok);
                return -1;
            }
            sim_set_target_cm((uint8_t)i, (int32_t)cm);
        }
    }
    return 0;
}

int main(int argc, char **argv)
{
    double seconds = 1.0;
    unsigned long start_us = 0, step_us = 20, baud = RING_BAUD;
    const char *targets = NULL, *out_path = NULL;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
            usage(stdout);
            return 0;
        }
        if (i + 1 >= argc) {
            fprintf(stderr, "ring_sim: %s needs a value\n", a);
            usage(stderr);
            return 2;
        }
        const char *v = argv[++i];
        int bad = 0;
        if (strcmp(a, "--seconds") == 0) {
            char *end = NULL;
            seconds = strtod(v, &end);
            bad = end == v || *end != '\0' || seconds <= 0.0 || seconds > 3600.0;
            if (bad) {
                fprintf(stderr, "ring_sim: --seconds: '%s' must be in (0, 3600]\n", v);
            }
        } else if (strcmp(a, "--start-us") == 0) {
            bad = parse_u32(a, v, &start_us) != 0;
        } else if (strcmp(a, "--step-us") == 0) {
            bad = parse_u32(a, v, &step_us) != 0 || step_us == 0;
        } else if (strcmp(a, "--baud") == 0) {
            bad = parse_u32(a, v, &baud) != 0 || baud == 0;
        } else if (strcmp(a, "--targets") == 0) {
            targets = v;
        } else if (strcmp(a, "--out") == 0) {
            out_path = v;
        } else {
            fprintf(stderr, "ring_sim: unknown option %s\n", a);
            usage(stderr);
            return 2;
        }
        if (bad) {
            return 2;
        }
    }

    sim_reset((uint32_t)start_us);
    if (targets != NULL && parse_targets(targets) != 0) {
        return 2;
    }
    hal_init((uint32_t)baud);
    static ring_app app;
    ring_app_config cfg;
    ring_app_default_config(&cfg);
    if (ring_app_init(&app, &cfg, hal_micros()) != RING_SCHED_OK) {
        fprintf(stderr, "ring_sim: the build's ring_config.h is inconsistent\n");
        return 2;
    }
    unsigned long long total_us = (unsigned long long)(seconds * 1e6);
    for (unsigned long long t = 0; t < total_us; t += step_us) {
        ring_app_step(&app);
        sim_advance((uint32_t)step_us);
    }

    size_t len = 0;
    const uint8_t *bytes = sim_output(&len, 0);
    FILE *out = out_path != NULL ? fopen(out_path, "wb") : stdout;
    if (out == NULL) {
        fprintf(stderr, "ring_sim: --out: cannot open %s: %s\n", out_path, strerror(errno));
        return 2;
    }
    if (len > 0 && fwrite(bytes, 1, len, out) != len) {
        fprintf(stderr, "ring_sim: write failed: %s\n", strerror(errno));
        return 1;
    }
    if (out != stdout) {
        fclose(out);
    }
    fprintf(stderr,
            "ring_sim: %.3f s simulated, %lu scans, %lu frames, %zu bytes on the wire, "
            "%lu scans superseded, %lu late triggers, %lu resyncs\n",
            seconds, (unsigned long)app.sched.scans, (unsigned long)app.frames_sent, len,
            (unsigned long)app.scans_superseded, (unsigned long)app.sched.late_triggers,
            (unsigned long)app.sched.resyncs);
    sim_free();
    return 0;
}
