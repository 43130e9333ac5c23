#define _GNU_SOURCE
#include "runtime.h"

#include <errno.h>
#include <fcntl.h>
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/signalfd.h>
#include <sys/socket.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "cli.h"

/* Upper bound on frames or reads handled per wake-up, so a flood on one
 * input cannot starve the periodic command and status. */
#define MAX_READS_PER_WAKE 64
/* How often a failed serial device or CAN socket is retried. */
#define SERIAL_REOPEN_PERIOD_MS 1000u
#define CAN_REOPEN_PERIOD_MS    1000u

typedef struct {
    int can_fd;
    const char *can_iface;
    uint32_t can_failed_ms;
    uint32_t can_reopens;
    uint32_t can_read_errors;
    int serial_fd;
    int signal_fd;
    const char *serial_path;
    speed_t serial_speed;
    uint32_t serial_failed_ms;
    uint32_t tx_errors;
    uint32_t serial_bytes;
    uint32_t serial_reopens;
} runtime_t;

static uint32_t monotonic_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    /* Wraps every 49 days; every age in the controller is wrap-safe. */
    return (uint32_t)((uint64_t)ts.tv_sec * 1000u + (uint64_t)ts.tv_nsec / 1000000u);
}

static bool baud_to_speed(long baud, speed_t *speed)
{
    static const struct {
        long baud;
        speed_t speed;
    } TABLE[] = {
        { 9600, B9600 },     { 19200, B19200 },   { 38400, B38400 },     { 57600, B57600 },
        { 115200, B115200 }, { 230400, B230400 }, { 460800, B460800 },   { 500000, B500000 },
        { 576000, B576000 }, { 921600, B921600 }, { 1000000, B1000000 }, { 2000000, B2000000 },
    };
    for (size_t i = 0; i < sizeof TABLE / sizeof TABLE[0]; ++i) {
        if (TABLE[i].baud == baud) {
            *speed = TABLE[i].speed;
            return true;
        }
    }
    return false;
}

static int open_can(const char *iface, bool report)
{
    const int fd = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (fd < 0) {
        if (report) {
            fprintf(stderr,
                    "wheelchair: --can %s: cannot create a CAN_RAW socket: %s (no SocketCAN "
                    "here? run under the bench's userspace CAN: hilbench vcan exec)\n",
                    iface, strerror(errno));
        }
        return -1;
    }
    if (strlen(iface) >= IFNAMSIZ) {
        if (report) {
            fprintf(stderr, "wheelchair: --can %s: interface name longer than %d characters\n",
                    iface, IFNAMSIZ - 1);
        }
        close(fd);
        return -1;
    }
    struct ifreq ifr;
    memset(&ifr, 0, sizeof ifr);
    memcpy(ifr.ifr_name, iface, strlen(iface));
    int ifindex = 0;
    if (ioctl(fd, SIOCGIFINDEX, &ifr) == 0) {
        ifindex = ifr.ifr_ifindex;
    } else {
        ifindex = (int)if_nametoindex(iface);
    }
    if (ifindex <= 0) {
        if (report) {
            fprintf(stderr,
                    "wheelchair: --can %s: no such CAN interface (bring it up first, e.g. "
                    "hilbench vcan up %s, or ip link add dev %s type vcan)\n",
                    iface, iface, iface);
        }
        close(fd);
        return -1;
    }
    struct sockaddr_can addr;
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    addr.can_ifindex = ifindex;
    if (bind(fd, (struct sockaddr *)&addr, sizeof addr) != 0) {
        if (report) {
            fprintf(stderr, "wheelchair: --can %s: bind failed: %s\n", iface, strerror(errno));
        }
        close(fd);
        return -1;
    }
    /* Non-blocking so a congested bus drops a frame instead of stalling the
     * loop; if the flag does not take, drain_can still never blocks. */
    const int flags = fcntl(fd, F_GETFL);
    if (flags >= 0) {
        (void)fcntl(fd, F_SETFL, flags | O_NONBLOCK);
    }
    return fd;
}

static int open_serial(const char *path, speed_t speed, bool report)
{
    const int fd = open(path, O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) {
        if (report) {
            fprintf(stderr, "wheelchair: --ultrasonic %s: cannot open: %s\n", path,
                    strerror(errno));
        }
        return -1;
    }
    struct termios tio;
    if (tcgetattr(fd, &tio) != 0) {
        if (report) {
            fprintf(stderr, "wheelchair: --ultrasonic %s: not a serial device: %s\n", path,
                    strerror(errno));
        }
        close(fd);
        return -1;
    }
    cfmakeraw(&tio); /* 8N1, no echo, no line discipline */
    tio.c_cflag |= CLOCAL | CREAD;
    tio.c_cflag &= ~(tcflag_t)(CSTOPB | PARENB | CRTSCTS);
    tio.c_cc[VMIN] = 0;
    tio.c_cc[VTIME] = 0;
    cfsetispeed(&tio, speed);
    cfsetospeed(&tio, speed);
    if (tcsetattr(fd, TCSANOW, &tio) != 0) {
        if (report) {
            fprintf(stderr, "wheelchair: --ultrasonic %s: cannot set raw 8N1: %s\n", path,
                    strerror(errno));
        }
        close(fd);
        return -1;
    }
    return fd;
}

static int open_signals(void)
{
    sigset_t mask;
    sigemptyset(&mask);
    sigaddset(&mask, SIGTERM);
    sigaddset(&mask, SIGINT);
    if (sigprocmask(SIG_BLOCK, &mask, NULL) != 0) {
        return -1;
    }
    signal(SIGPIPE, SIG_IGN);
    return signalfd(-1, &mask, SFD_CLOEXEC | SFD_NONBLOCK);
}

static void send_frames(runtime_t *rt, const can_tx_frame_t *frames, size_t count)
{
    for (size_t i = 0; i < count; ++i) {
        if (rt->can_fd < 0) {
            rt->tx_errors++;
            continue;
        }
        struct can_frame frame;
        memset(&frame, 0, sizeof frame);
        frame.can_id = frames[i].id;
        frame.can_dlc = frames[i].len;
        memcpy(frame.data, frames[i].data, frames[i].len);
        /* A full TX queue drops the frame rather than stalling the loop;
         * the next period sends a fresh one anyway. */
        if (write(rt->can_fd, &frame, sizeof frame) != (ssize_t)sizeof frame) {
            rt->tx_errors++;
        }
    }
}

static bool fd_readable(int fd)
{
    struct pollfd pfd = { .fd = fd, .events = POLLIN, .revents = 0 };
    return poll(&pfd, 1, 0) > 0 && (pfd.revents & POLLIN);
}

/* Errors that mean the socket or its interface is gone, not one bad read. */
static bool can_error_is_fatal(int err)
{
    return err == ENODEV || err == ENETDOWN || err == ENXIO || err == EBADF || err == ENOTCONN ||
           err == ECONNRESET || err == EPIPE || err == ENOTSOCK;
}

/* Returns false when the CAN socket itself failed. */
static bool drain_can(runtime_t *rt, controller_t *ctl)
{
    for (int i = 0; i < MAX_READS_PER_WAKE; ++i) {
        /* The first read follows a POLLIN; later ones ask poll again, so a
         * socket that ignores O_NONBLOCK still never blocks the loop. */
        if (i > 0 && !fd_readable(rt->can_fd)) {
            break;
        }
        struct can_frame frame;
        const ssize_t n = read(rt->can_fd, &frame, sizeof frame);
        if (n < 0) {
            if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) {
                break;
            }
            if (!can_error_is_fatal(errno)) {
                /* One bad datagram (EIO, EMSGSIZE, ...) was consumed: count
                 * it and keep the socket; dropping the bus for a second
                 * would be worse than the frame it cost. */
                if (rt->can_read_errors++ == 0) {
                    fprintf(stderr, "wheelchair: --can %s: read error: %s (counted, going on)\n",
                            rt->can_iface, strerror(errno));
                }
                continue;
            }
            fprintf(stderr, "wheelchair: --can %s: read failed: %s\n", rt->can_iface,
                    strerror(errno));
            return false;
        }
        if (n == 0) {
            fprintf(stderr, "wheelchair: --can %s: socket closed\n", rt->can_iface);
            return false;
        }
        const uint32_t now = monotonic_ms();
        can_tx_frame_t out[CONTROLLER_MAX_TX];
        size_t count = 0;
        if (n != (ssize_t)sizeof frame) {
            count = controller_on_can(ctl, 0, true, frame.data, 0, now, out);
        } else {
            const bool flagged = (frame.can_id & (CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_ERR_FLAG)) != 0;
            const uint8_t len = frame.can_dlc > CAN_MAX_DLEN ? CAN_MAX_DLEN : frame.can_dlc;
            count = controller_on_can(ctl, frame.can_id & CAN_SFF_MASK, flagged, frame.data, len,
                                      now, out);
        }
        send_frames(rt, out, count);
    }
    return true;
}

/* The CAN socket failed mid-run (interface taken down, bus gone). The
 * controller keeps its clock and state; frames are dropped until the
 * socket can be opened again, and the power module brakes on link loss. */
static void can_failed(runtime_t *rt)
{
    fprintf(stderr, "wheelchair: --can %s: lost; retrying every %u ms\n", rt->can_iface,
            CAN_REOPEN_PERIOD_MS);
    close(rt->can_fd);
    rt->can_fd = -1;
    rt->can_failed_ms = monotonic_ms();
}

static void serial_failed(runtime_t *rt, controller_t *ctl, const char *why)
{
    fprintf(stderr, "wheelchair: --ultrasonic %s: %s; safe stop, retrying every %u ms\n",
            rt->serial_path, why, SERIAL_REOPEN_PERIOD_MS);
    close(rt->serial_fd);
    rt->serial_fd = -1;
    rt->serial_failed_ms = monotonic_ms();
    controller_set_serial_failed(ctl, true);
}

static void drain_serial(runtime_t *rt, controller_t *ctl)
{
    for (int i = 0; i < MAX_READS_PER_WAKE; ++i) {
        uint8_t buf[512];
        const ssize_t n = read(rt->serial_fd, buf, sizeof buf);
        if (n > 0) {
            rt->serial_bytes += (uint32_t)n;
            controller_on_serial(ctl, buf, (size_t)n, monotonic_ms());
            continue;
        }
        /* With VMIN = VTIME = 0 a tty reads 0 bytes when it is merely
         * empty; a real hang-up shows as POLLHUP or EIO instead. */
        if (n == 0 || errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) {
            return;
        }
        serial_failed(rt, ctl, strerror(errno));
        return;
    }
}

static void print_stats(const runtime_t *rt, const controller_t *ctl)
{
    const controller_stats_t *s = &ctl->stats;
    const sensor_rx_stats_t *m = &ctl->mavlink.stats;
    fprintf(stderr,
            "wheelchair: stats can_frames=%u can_ignored=%u can_bad_length=%u can_bad_crc=%u "
            "can_repeated_counter=%u joystick_accepted=%u odometry_accepted=%u "
            "motor_commands_sent=%u safe_stop_commands=%u status_sent=%u tx_errors=%u "
            "can_reopens=%u can_read_errors=%u serial_bytes=%u serial_reopens=%u "
            "mavlink_ok=%u mavlink_bad_crc=%u heartbeats=%u distance_readings=%u "
            "distance_rejected=%u mavlink_other=%u\n",
            s->can_frames, s->can_ignored, s->can_bad_length, s->can_bad_crc,
            s->can_repeated_counter, s->joystick_accepted, s->odometry_accepted,
            s->motor_commands_sent, s->safe_stop_commands, s->status_sent, rt->tx_errors,
            rt->can_reopens, rt->can_read_errors, rt->serial_bytes, rt->serial_reopens,
            m->frames_ok, m->frames_bad_crc, m->heartbeats, m->distance_readings,
            m->distance_rejected, m->other_messages);
}

int runtime_main(int argc, char **argv, controller_mode_t mode)
{
    cli_options_t options;
    options.controller.mode = mode;
    const int parsed = cli_parse(argc, argv, &options, stderr);
    if (parsed != 0) {
        return parsed;
    }
    const char *program = argc > 0 ? argv[0] : "wheelchair-assist";
    if (options.help) {
        cli_print_usage(program, mode, stdout);
        return 0;
    }
    runtime_t rt;
    memset(&rt, 0, sizeof rt);
    rt.serial_path = options.ultrasonic_path;
    if (!baud_to_speed(options.baud, &rt.serial_speed)) {
        fprintf(stderr,
                "%s: --baud %ld is not a supported rate; use one of 9600 19200 38400 "
                "57600 115200 230400 460800 500000 576000 921600 1000000 2000000\n",
                program, options.baud);
        return 2;
    }
    rt.signal_fd = open_signals();
    if (rt.signal_fd < 0) {
        fprintf(stderr, "%s: cannot set up signal handling: %s\n", program, strerror(errno));
        return 1;
    }
    rt.can_iface = options.can_iface;
    rt.can_fd = open_can(options.can_iface, true);
    if (rt.can_fd < 0) {
        return 1;
    }
    rt.serial_fd = open_serial(options.ultrasonic_path, rt.serial_speed, true);
    if (rt.serial_fd < 0) {
        return 1;
    }

    static controller_t ctl; /* static: keeps ~1 KiB of parser state off the stack */
    controller_init(&ctl, &options.controller, monotonic_ms());
    fprintf(stderr,
            "wheelchair: %s on %s, ring %s @ %ld baud, d_stop=%.3f m d_max=%.3f m, timeouts "
            "joystick=%u odometry=%u sensor=%u heartbeat=%u ms\n",
            mode == CONTROLLER_MODE_PASSTHROUGH ? "passthrough" : "assist", options.can_iface,
            options.ultrasonic_path, options.baud, (double)options.controller.assist.d_stop_m,
            (double)options.controller.assist.d_max_m,
            options.controller.supervisor.joystick_timeout_ms,
            options.controller.supervisor.odometry_timeout_ms,
            options.controller.supervisor.sensor_timeout_ms,
            options.controller.supervisor.heartbeat_timeout_ms);

    int status = 0;
    for (;;) {
        uint32_t now = monotonic_ms();
        can_tx_frame_t out[CONTROLLER_MAX_TX];
        send_frames(&rt, out, controller_poll(&ctl, now, out));

        if (rt.can_fd < 0 && (uint32_t)(now - rt.can_failed_ms) >= CAN_REOPEN_PERIOD_MS) {
            rt.can_failed_ms = now;
            rt.can_fd = open_can(rt.can_iface, false);
            if (rt.can_fd >= 0) {
                rt.can_reopens++;
                fprintf(stderr, "wheelchair: --can %s reopened\n", rt.can_iface);
            }
        }
        if (rt.serial_fd < 0 && (uint32_t)(now - rt.serial_failed_ms) >= SERIAL_REOPEN_PERIOD_MS) {
            rt.serial_failed_ms = now;
            rt.serial_fd = open_serial(rt.serial_path, rt.serial_speed, false);
            if (rt.serial_fd >= 0) {
                rt.serial_reopens++;
                controller_set_serial_failed(&ctl, false);
                fprintf(stderr, "wheelchair: --ultrasonic %s reopened\n", rt.serial_path);
            }
        }

        struct pollfd fds[3] = {
            { .fd = rt.signal_fd, .events = POLLIN, .revents = 0 },
            { .fd = rt.can_fd, .events = POLLIN, .revents = 0 },
            { .fd = rt.serial_fd, .events = POLLIN, .revents = 0 }, /* -1 is skipped by poll */
        };
        uint32_t wait_ms = controller_ms_until_due(&ctl, now);
        if ((rt.serial_fd < 0 || rt.can_fd < 0) && wait_ms > SERIAL_REOPEN_PERIOD_MS) {
            wait_ms = SERIAL_REOPEN_PERIOD_MS;
        }
        /* +1: wake just after the deadline, not just before it. */
        const int ready = poll(fds, 3, (int)wait_ms + 1);
        if (ready < 0) {
            if (errno == EINTR) {
                continue;
            }
            fprintf(stderr, "%s: poll failed: %s\n", program, strerror(errno));
            status = 1;
            break;
        }
        if (fds[0].revents & POLLIN) {
            struct signalfd_siginfo info;
            if (read(rt.signal_fd, &info, sizeof info) == (ssize_t)sizeof info) {
                fprintf(stderr, "wheelchair: signal %u, stopping\n", info.ssi_signo);
            }
            break;
        }
        if (rt.can_fd >= 0 && (fds[1].revents & POLLIN)) {
            if (!drain_can(&rt, &ctl)) {
                can_failed(&rt);
            }
        } else if (rt.can_fd >= 0 && (fds[1].revents & (POLLERR | POLLHUP | POLLNVAL))) {
            can_failed(&rt);
        }
        if (rt.serial_fd >= 0 && (fds[2].revents & POLLIN)) {
            drain_serial(&rt, &ctl);
        }
        /* A hung-up tty polls POLLIN|POLLHUP and reads 0 for ever: take what was
         * left, then treat it as gone, or the loop spins at full CPU. */
        if (rt.serial_fd >= 0 && (fds[2].revents & (POLLERR | POLLHUP | POLLNVAL))) {
            serial_failed(&rt, &ctl, "hang-up");
        }
    }
    print_stats(&rt, &ctl);
    if (rt.can_fd >= 0) {
        close(rt.can_fd);
    }
    if (rt.serial_fd >= 0) {
        close(rt.serial_fd);
    }
    close(rt.signal_fd);
    return status;
}
