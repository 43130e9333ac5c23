/* The Linux DUT: raw CAN socket + serial port + signalfd in one poll loop
 * around the pure controller. */
#ifndef WHEELCHAIR_RUNTIME_H
#define WHEELCHAIR_RUNTIME_H

#include "controller.h"

/* Runs a DUT binary's main: parses argv, opens the devices, loops until
 * SIGTERM/SIGINT. Returns the process exit status (0 clean, 1 device or
 * I/O set-up error, 2 bad options). */
int runtime_main(int argc, char **argv, controller_mode_t mode);

#endif
