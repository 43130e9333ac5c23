/*
 * hilvcan-perf: plain SocketCAN load generator and probe for the benchmark
 * (src/hilbench/perf/vcan.py). It uses only the CAN_RAW API, so it measures
 * whatever backend it runs on: the hilvcan preload or kernel vcan.
 *
 *   hilvcan-perf pong IFACE           answer each 0x100 with 0x101 until 0x1FF
 *   hilvcan-perf ping IFACE COUNT     one-way latency of the answers, in us
 *   hilvcan-perf sink IFACE COUNT     receive COUNT frames, print the rate
 *   hilvcan-perf source IFACE COUNT [RATE]  send COUNT frames, paced to RATE/s if given
 */
#define _GNU_SOURCE
#include <errno.h>
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <time.h>
#include <unistd.h>

static uint64_t mono_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000ull + (uint64_t)ts.tv_nsec;
}

static int open_bound(const char *ifname)
{
    int s = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (s < 0) {
        perror("socket");
        exit(1);
    }
    struct ifreq ifr;
    memset(&ifr, 0, sizeof(ifr));
    snprintf(ifr.ifr_name, sizeof(ifr.ifr_name), "%s", ifname);
    if (ioctl(s, SIOCGIFINDEX, &ifr) < 0) {
        fprintf(stderr, "hilvcan-perf: interface %s: %s\n", ifname, strerror(errno));
        exit(1);
    }
    struct sockaddr_can addr = { .can_family = AF_CAN, .can_ifindex = ifr.ifr_ifindex };
    if (bind(s, (struct sockaddr *)&addr, sizeof(addr)) < 0) {
        perror("bind");
        exit(1);
    }
    return s;
}

static void filter_one(int s, canid_t id)
{
    struct can_filter f = { id, CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG };
    setsockopt(s, SOL_CAN_RAW, CAN_RAW_FILTER, &f, sizeof(f));
}

static void put_stamp(struct can_frame *f, uint64_t t)
{
    f->len = 8;
    memcpy(f->data, &t, sizeof(t));
}

static int pong(const char *ifname)
{
    int s = open_bound(ifname);
    struct can_filter f[2] = { { 0x100, CAN_SFF_MASK }, { 0x1FF, CAN_SFF_MASK } };
    setsockopt(s, SOL_CAN_RAW, CAN_RAW_FILTER, f, sizeof(f));
    printf("ready\n");
    fflush(stdout);
    struct can_frame in, out = { .can_id = 0x101 };
    for (;;) {
        if (read(s, &in, sizeof(in)) != CAN_MTU)
            return 1;
        if (in.can_id == 0x1FF)
            return 0;
        put_stamp(&out, mono_ns());
        if (write(s, &out, sizeof(out)) != CAN_MTU)
            return 1;
    }
}

static int cmp_u64(const void *a, const void *b)
{
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return x < y ? -1 : x > y;
}

static int ping(const char *ifname, long count)
{
    int s = open_bound(ifname);
    filter_one(s, 0x101);
    uint64_t *oneway = calloc((size_t)count, sizeof(uint64_t));
    uint64_t *rtt = calloc((size_t)count, sizeof(uint64_t));
    if (!oneway || !rtt)
        return 1;
    struct can_frame out = { .can_id = 0x100 }, in;
    struct pollfd p = { .fd = s, .events = POLLIN };
    for (long i = 0; i < count; i++) {
        uint64_t t0 = mono_ns();
        put_stamp(&out, t0);
        if (write(s, &out, sizeof(out)) != CAN_MTU) {
            perror("write");
            return 1;
        }
        if (poll(&p, 1, 2000) != 1 || read(s, &in, sizeof(in)) != CAN_MTU) {
            fprintf(stderr, "hilvcan-perf: no answer to ping %ld\n", i);
            return 1;
        }
        uint64_t t2 = mono_ns(), t1;
        memcpy(&t1, in.data, sizeof(t1));
        oneway[i] = t2 - t1;
        rtt[i] = t2 - t0;
    }
    struct can_frame stop = { .can_id = 0x1FF };
    if (write(s, &stop, sizeof(stop)) != CAN_MTU)
        return 1;
    qsort(oneway, (size_t)count, sizeof(uint64_t), cmp_u64);
    qsort(rtt, (size_t)count, sizeof(uint64_t), cmp_u64);
    printf("oneway_median_us %.2f\noneway_p99_us %.2f\nrtt_median_us %.2f\nsamples %ld\n",
           (double)oneway[count / 2] / 1e3, (double)oneway[(count * 99) / 100] / 1e3,
           (double)rtt[count / 2] / 1e3, count);
    return 0;
}

static int sink(const char *ifname, long count)
{
    int s = open_bound(ifname);
    int big = 8 << 20;
    setsockopt(s, SOL_SOCKET, SO_RCVBUF, &big, sizeof(big));
    /* A receive timeout instead of poll(): one system call per frame. */
    struct timeval tmo = { .tv_sec = 2, .tv_usec = 0 };
    setsockopt(s, SOL_SOCKET, SO_RCVTIMEO, &tmo, sizeof(tmo));
    printf("ready\n");
    fflush(stdout);
    struct can_frame f;
    long got = 0;
    uint64_t first = 0, last = 0;
    while (got < count) {
        ssize_t n = read(s, &f, sizeof(f));
        if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK))
            break; /* the source has stopped and frames were lost */
        if (n != CAN_MTU)
            return 1;
        last = mono_ns();
        if (got++ == 0)
            first = last;
    }
    double secs = (double)(last - first) / 1e9;
    printf("received %ld\nseconds %.6f\nrate %.0f\n", got, secs,
           secs > 0 ? (double)(got - 1) / secs : 0.0);
    return 0;
}

/* rate 0: as fast as writes are accepted; otherwise paced to `rate` frames/s. */
static int source(const char *ifname, long count, double rate)
{
    int s = open_bound(ifname);
    filter_one(s, 0x7FF); /* transmit only: do not queue anything for this socket */
    struct can_frame f = { .can_id = 0x200, .len = 8 };
    uint64_t t0 = mono_ns();
    for (long i = 0; i < count; i++) {
        if (rate > 0 && i % 16 == 0) {
            uint64_t due = t0 + (uint64_t)((double)i * 1e9 / rate);
            uint64_t now = mono_ns();
            if (due > now) {
                struct timespec d = { .tv_sec = 0, .tv_nsec = (long)(due - now) };
                nanosleep(&d, NULL);
            }
        }
        memcpy(f.data, &i, sizeof(i));
        while (write(s, &f, sizeof(f)) != CAN_MTU) {
            if (errno != ENOBUFS && errno != EAGAIN) {
                perror("write");
                return 1;
            }
            struct pollfd p = { .fd = s, .events = POLLOUT };
            poll(&p, 1, 10);
        }
    }
    double secs = (double)(mono_ns() - t0) / 1e9;
    printf("sent %ld\nseconds %.6f\nrate %.0f\n", count, secs, (double)count / secs);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc >= 3 && strcmp(argv[1], "pong") == 0)
        return pong(argv[2]);
    long count = argc >= 4 ? strtol(argv[3], NULL, 10) : 0;
    if (argc >= 4 && count > 0) {
        if (strcmp(argv[1], "ping") == 0)
            return ping(argv[2], count);
        if (strcmp(argv[1], "sink") == 0)
            return sink(argv[2], count);
        if (strcmp(argv[1], "source") == 0)
            return source(argv[2], count, argc >= 5 ? strtod(argv[4], NULL) : 0.0);
    }
    fprintf(stderr,
            "usage: hilvcan-perf pong IFACE | ping|sink IFACE COUNT | source IFACE COUNT [RATE]\n");
    return 2;
}
