/* Command line of the Linux DUT binaries (docs/contracts/dut-launch.md). */
#ifndef WHEELCHAIR_CLI_H
#define WHEELCHAIR_CLI_H

#include <stdbool.h>
#include <stdio.h>

#include "controller.h"

#define CLI_DEFAULT_BAUD 230400L

typedef struct {
    const char *can_iface;
    const char *ultrasonic_path;
    long baud;
    bool help;
    controller_config_t controller;
} cli_options_t;

/* Parses argv into *options (mode taken from *options on entry). Returns 0
 * on success; on bad input writes a message naming the option and the fix
 * to err and returns 2. */
int cli_parse(int argc, char **argv, cli_options_t *options, FILE *err);

/* Writes --help text with the documented defaults. */
void cli_print_usage(const char *program, controller_mode_t mode, FILE *out);

#endif
