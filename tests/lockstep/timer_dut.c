/*
 * Timer test DUT for lockstep: behaviour driven only by its own timers.
 *
 * A CLOCK_MONOTONIC timerfd fires every 30 ms; the main loop waits on it with a
 * 20 ms timeout (poll, ppoll, select or epoll_wait, by --wait), and every 4th
 * tick it also sleeps 5 ms (nanosleep). Each event is printed with the monotonic
 * time since start in whole ms, so the output on virtual time must equal the
 * schedule exactly, and on real time must match it within scheduling jitter.
 *
 * usage: timer-dut [--wait poll|ppoll|select|epoll] [--ticks N]
 */
#define _GNU_SOURCE
#include <errno.h>
#include <poll.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/epoll.h>
#include <sys/select.h>
#include <sys/time.h>
#include <sys/timerfd.h>
#include <time.h>
#include <unistd.h>

#define PERIOD_MS  30
#define TIMEOUT_MS 20
#define NAP_MS     5

static int64_t now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000 + ts.tv_nsec / 1000;
}

/* Wait for the timer fd with a TIMEOUT_MS timeout; 1 when it is readable. */
static int wait_timer(const char *how, int tfd, int epfd)
{
    if (strcmp(how, "poll") == 0) {
        struct pollfd p = { .fd = tfd, .events = POLLIN, .revents = 0 };
        return poll(&p, 1, TIMEOUT_MS);
    }
    if (strcmp(how, "ppoll") == 0) {
        struct pollfd p = { .fd = tfd, .events = POLLIN, .revents = 0 };
        struct timespec t = { 0, TIMEOUT_MS * 1000000L };
        return ppoll(&p, 1, &t, NULL);
    }
    if (strcmp(how, "select") == 0) {
        fd_set r;
        FD_ZERO(&r);
        FD_SET(tfd, &r);
        struct timeval tv = { 0, TIMEOUT_MS * 1000 };
        return select(tfd + 1, &r, NULL, NULL, &tv);
    }
    struct epoll_event ev;
    return epoll_wait(epfd, &ev, 1, TIMEOUT_MS);
}

int main(int argc, char **argv)
{
    const char *how = "poll";
    long ticks = 20;
    for (int i = 1; i + 1 < argc; i += 2) {
        if (strcmp(argv[i], "--wait") == 0)
            how = argv[i + 1];
        else if (strcmp(argv[i], "--ticks") == 0)
            ticks = strtol(argv[i + 1], NULL, 10);
    }
    if (strcmp(how, "poll") && strcmp(how, "ppoll") && strcmp(how, "select") &&
        strcmp(how, "epoll")) {
        fprintf(stderr, "timer-dut: --wait %s: use poll, ppoll, select or epoll\n", how);
        return 2;
    }
    setvbuf(stdout, NULL, _IOLBF, 0);
    int tfd = timerfd_create(CLOCK_MONOTONIC, TFD_CLOEXEC);
    int epfd = epoll_create1(EPOLL_CLOEXEC);
    struct epoll_event ev = { .events = EPOLLIN, .data.fd = tfd };
    if (tfd < 0 || epfd < 0 || epoll_ctl(epfd, EPOLL_CTL_ADD, tfd, &ev) < 0) {
        perror("timer-dut: setup");
        return 1;
    }
    const int64_t t0 = now_us();
    struct itimerspec its = { .it_interval = { 0, PERIOD_MS * 1000000L },
                              .it_value = { 0, PERIOD_MS * 1000000L } };
    timerfd_settime(tfd, 0, &its, NULL);
    long seen = 0;
    while (seen < ticks) {
        int r = wait_timer(how, tfd, epfd);
        const long ms = (long)((now_us() - t0 + 500) / 1000);
        if (r < 0) {
            if (errno == EINTR)
                continue;
            perror("timer-dut: wait");
            return 1;
        }
        if (r == 0) {
            printf("%ld timeout\n", ms);
            continue;
        }
        uint64_t n = 0;
        if (read(tfd, &n, sizeof(n)) != (ssize_t)sizeof(n)) {
            perror("timer-dut: read");
            return 1;
        }
        seen += (long)n;
        printf("%ld tick %ld x%llu\n", ms, seen, (unsigned long long)n);
        if (seen % 4 == 0) {
            struct timespec nap = { 0, NAP_MS * 1000000L };
            nanosleep(&nap, NULL);
            printf("%ld nap\n", (long)((now_us() - t0 + 500) / 1000));
        }
    }
    struct itimerspec left;
    timerfd_gettime(tfd, &left);
    printf("%ld done next_in_ms=%ld\n", (long)((now_us() - t0 + 500) / 1000),
           (long)((left.it_value.tv_nsec + 500000) / 1000000));
    return 0;
}
