#define _GNU_SOURCE
#include "cli.h"

#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

enum {
    OPT_CAN = 1000,
    OPT_ULTRASONIC,
    OPT_BAUD,
    OPT_D_STOP,
    OPT_D_MAX,
    OPT_JOYSTICK_TIMEOUT,
    OPT_ODOMETRY_TIMEOUT,
    OPT_SENSOR_TIMEOUT,
    OPT_HEARTBEAT_TIMEOUT,
    OPT_HELP
};

static const struct option LONG_OPTIONS[] = {
    { "can", required_argument, NULL, OPT_CAN },
    { "ultrasonic", required_argument, NULL, OPT_ULTRASONIC },
    { "baud", required_argument, NULL, OPT_BAUD },
    { "d-stop", required_argument, NULL, OPT_D_STOP },
    { "d-max", required_argument, NULL, OPT_D_MAX },
    { "joystick-timeout", required_argument, NULL, OPT_JOYSTICK_TIMEOUT },
    { "odometry-timeout", required_argument, NULL, OPT_ODOMETRY_TIMEOUT },
    { "sensor-timeout", required_argument, NULL, OPT_SENSOR_TIMEOUT },
    { "heartbeat-timeout", required_argument, NULL, OPT_HEARTBEAT_TIMEOUT },
    { "help", no_argument, NULL, OPT_HELP },
    { NULL, 0, NULL, 0 },
};

void cli_print_usage(const char *program, controller_mode_t mode, FILE *out)
{
    fprintf(out,
            "usage: %s --can IFACE --ultrasonic DEV [options]\n"
            "\n",
            program);
    if (mode == CONTROLLER_MODE_PASSTHROUGH) {
        fprintf(out, "Test DUT: forwards JOYSTICK_DEMAND unchanged as MOTOR_COMMAND and ignores\n"
                     "the ultrasonic ring and odometry (a controller that must collide).\n\n");
    } else {
        fprintf(out, "Reference assistive controller (Teodorescu et al., Algorithms 1 and 2).\n\n");
    }
    fprintf(out,
            "  --can IFACE               SocketCAN interface (e.g. vcan0), required\n"
            "  --ultrasonic DEV          serial device of the ultrasonic ring, required\n"
            "  --baud N                  serial baud rate, 8N1 raw (default %ld)\n"
            "  --d-stop M                f(d) = -1 at and below this distance from the\n"
            "                            sensor, metres (default %.2f)\n"
            "  --d-max M                 f(d) = 0 at and beyond this distance, metres\n"
            "                            (default %.2f, the ring's range)\n"
            "  --joystick-timeout MS     safe stop if no valid JOYSTICK_DEMAND (default %u)\n"
            "  --odometry-timeout MS     safe stop if no valid ODOMETRY (default %u)\n"
            "  --sensor-timeout MS       safe stop if any sensor is silent (default %u)\n"
            "  --heartbeat-timeout MS    safe stop if no sensor-board HEARTBEAT (default %u)\n"
            "  --help                    this text\n"
            "\n"
            "Exits 0 on SIGTERM or SIGINT, 2 on bad options, 1 if a device cannot be opened.\n",
            CLI_DEFAULT_BAUD, (double)ASSIST_DEFAULT_D_STOP_M, (double)ASSIST_DEFAULT_D_MAX_M,
            SUPERVISOR_DEFAULT_JOYSTICK_TIMEOUT_MS, SUPERVISOR_DEFAULT_ODOMETRY_TIMEOUT_MS,
            SUPERVISOR_DEFAULT_SENSOR_TIMEOUT_MS, SUPERVISOR_DEFAULT_HEARTBEAT_TIMEOUT_MS);
}

static bool parse_metres(const char *text, float *value)
{
    char *end = NULL;
    errno = 0;
    const double parsed = strtod(text, &end);
    if (errno != 0 || end == text || *end != '\0' || !isfinite(parsed) || parsed < 0.0 ||
        parsed > 100.0) {
        return false;
    }
    *value = (float)parsed;
    return true;
}

static bool parse_long_in(const char *text, long min, long max, long *value)
{
    char *end = NULL;
    errno = 0;
    const long parsed = strtol(text, &end, 10);
    if (errno != 0 || end == text || *end != '\0' || parsed < min || parsed > max) {
        return false;
    }
    *value = parsed;
    return true;
}

static bool parse_timeout(const char *text, uint32_t *value)
{
    long parsed = 0;
    if (!parse_long_in(text, 1, 600000, &parsed)) {
        return false;
    }
    *value = (uint32_t)parsed;
    return true;
}

int cli_parse(int argc, char **argv, cli_options_t *options, FILE *err)
{
    const char *program = argc > 0 ? argv[0] : "wheelchair-assist";
    const controller_mode_t mode = options->controller.mode;
    options->can_iface = NULL;
    options->ultrasonic_path = NULL;
    options->baud = CLI_DEFAULT_BAUD;
    options->help = false;
    options->controller = controller_default_config();
    options->controller.mode = mode;
    supervisor_params_t *sup = &options->controller.supervisor;

    optind = 1;
    opterr = 0;
    for (;;) {
        const int opt = getopt_long(argc, argv, ":", LONG_OPTIONS, NULL);
        if (opt == -1) {
            break;
        }
        const char *arg = optarg;
        switch (opt) {
        case OPT_CAN:
            options->can_iface = arg;
            break;
        case OPT_ULTRASONIC:
            options->ultrasonic_path = arg;
            break;
        case OPT_BAUD:
            if (!parse_long_in(arg, 1, 4000000, &options->baud)) {
                fprintf(err,
                        "%s: --baud must be a positive integer baud rate (got '%s'); "
                        "e.g. --baud 230400\n",
                        program, arg);
                return 2;
            }
            break;
        case OPT_D_STOP:
            if (!parse_metres(arg, &options->controller.assist.d_stop_m)) {
                fprintf(err,
                        "%s: --d-stop must be a distance in metres between 0 and 100 "
                        "(got '%s'); e.g. --d-stop 0.5\n",
                        program, arg);
                return 2;
            }
            break;
        case OPT_D_MAX:
            if (!parse_metres(arg, &options->controller.assist.d_max_m)) {
                fprintf(err,
                        "%s: --d-max must be a distance in metres between 0 and 100 "
                        "(got '%s'); e.g. --d-max 2.8\n",
                        program, arg);
                return 2;
            }
            break;
        case OPT_JOYSTICK_TIMEOUT:
        case OPT_ODOMETRY_TIMEOUT:
        case OPT_SENSOR_TIMEOUT:
        case OPT_HEARTBEAT_TIMEOUT: {
            uint32_t *target = opt == OPT_JOYSTICK_TIMEOUT   ? &sup->joystick_timeout_ms
                               : opt == OPT_ODOMETRY_TIMEOUT ? &sup->odometry_timeout_ms
                               : opt == OPT_SENSOR_TIMEOUT   ? &sup->sensor_timeout_ms
                                                             : &sup->heartbeat_timeout_ms;
            const char *name = opt == OPT_JOYSTICK_TIMEOUT   ? "--joystick-timeout"
                               : opt == OPT_ODOMETRY_TIMEOUT ? "--odometry-timeout"
                               : opt == OPT_SENSOR_TIMEOUT   ? "--sensor-timeout"
                                                             : "--heartbeat-timeout";
            if (!parse_timeout(arg, target)) {
                fprintf(err,
                        "%s: %s must be a whole number of milliseconds from 1 to 600000 "
                        "(got '%s'); e.g. %s 100\n",
                        program, name, arg, name);
                return 2;
            }
            break;
        }
        case OPT_HELP:
            options->help = true;
            return 0;
        case ':':
            fprintf(err, "%s: option %s needs a value; see --help\n", program, argv[optind - 1]);
            return 2;
        default:
            fprintf(err, "%s: unknown option '%s'; see --help\n", program, argv[optind - 1]);
            return 2;
        }
    }
    if (optind < argc) {
        fprintf(err, "%s: unexpected argument '%s'; all settings are --options, see --help\n",
                program, argv[optind]);
        return 2;
    }
    if (options->can_iface == NULL || options->can_iface[0] == '\0') {
        fprintf(err, "%s: --can IFACE is required (the SocketCAN interface, e.g. --can vcan0)\n",
                program);
        return 2;
    }
    if (options->ultrasonic_path == NULL || options->ultrasonic_path[0] == '\0') {
        fprintf(err,
                "%s: --ultrasonic DEV is required (the ring's serial device, e.g. "
                "--ultrasonic /dev/ttyACM0)\n",
                program);
        return 2;
    }
    if (!assist_params_valid(&options->controller.assist)) {
        fprintf(err, "%s: --d-max (%.3f m) must be greater than --d-stop (%.3f m)\n", program,
                (double)options->controller.assist.d_max_m,
                (double)options->controller.assist.d_stop_m);
        return 2;
    }
    return 0;
}
