/* Shared by the hostile test DUTs: the DUT launch contract's options
 * (--can IFACE --ultrasonic DEV --baud N) and a raw CAN socket. Each hostile
 * DUT misbehaves in one way the bench must survive; see README.md here. */
#ifndef HOSTILE_H
#define HOSTILE_H

#define _GNU_SOURCE
#include <errno.h>
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

struct hostile_args {
    const char *can;
    const char *ultrasonic;
    long baud;
};

static inline struct hostile_args hostile_parse(int argc, char **argv)
{
    struct hostile_args a = { "vcan0", "/dev/null", 230400 };
    for (int i = 1; i + 1 < argc; i++) {
        if (strcmp(argv[i], "--can") == 0) {
            a.can = argv[++i];
        } else if (strcmp(argv[i], "--ultrasonic") == 0) {
            a.ultrasonic = argv[++i];
        } else if (strcmp(argv[i], "--baud") == 0) {
            a.baud = strtol(argv[++i], NULL, 10);
        }
    }
    return a;
}

/* A CAN_RAW socket bound to `iface`, FD frames enabled if `fd_frames`; exits 1 on error. */
static inline int hostile_can(const char *iface, int fd_frames)
{
    const int s = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (s < 0) {
        perror("socket(PF_CAN)");
        exit(1);
    }
    if (fd_frames) {
        const int on = 1;
        if (setsockopt(s, SOL_CAN_RAW, CAN_RAW_FD_FRAMES, &on, sizeof on) != 0) {
            perror("setsockopt(CAN_RAW_FD_FRAMES)");
        }
    }
    struct ifreq ifr;
    memset(&ifr, 0, sizeof ifr);
    snprintf(ifr.ifr_name, sizeof ifr.ifr_name, "%s", iface);
    if (ioctl(s, SIOCGIFINDEX, &ifr) != 0) {
        perror("SIOCGIFINDEX");
        exit(1);
    }
    struct sockaddr_can addr;
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    addr.can_ifindex = ifr.ifr_ifindex;
    if (bind(s, (struct sockaddr *)&addr, sizeof addr) != 0) {
        perror("bind(CAN)");
        exit(1);
    }
    return s;
}

static inline void hostile_sleep_ms(long ms)
{
    struct timespec ts = { ms / 1000, (ms % 1000) * 1000000L };
    while (nanosleep(&ts, &ts) != 0 && errno == EINTR) {
    }
}

#endif
