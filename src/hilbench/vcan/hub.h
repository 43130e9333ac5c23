/*
 * What the hub's parts share: interfaces, clients, routing (hub.c) and the
 * CAN_BCM transmit side (bcm.c).
 */
#ifndef HILVCAN_HUB_H
#define HILVCAN_HUB_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "hilvcan_proto.h"

#define LOAD_BUCKETS   10
#define LOAD_BUCKET_NS 100000000ull /* 10 x 100 ms = a 1 s load window */

struct filt {
    uint32_t id;
    uint32_t mask;
    bool inv;
    bool err;
};

struct iface {
    bool used;
    char name[16];
    int32_t ifindex;
    uint32_t mtu;
    uint32_t bitrate;
    uint64_t frames, bits, drops;
    uint64_t peak_bits; /* busiest bucket so far */
    uint64_t bucket_bits[LOAD_BUCKETS];
    uint64_t bucket_epoch[LOAD_BUCKETS];
};

enum client_kind { CLIENT_PENDING, CLIENT_CAN, CLIENT_BCM };

struct bcm_task;

/* Datagrams routed to a client of the hub's own process that takes them by a call instead
 * of reading its socket (libhilvcanhub.so, hv_inproc_take): each is a uint32_t length and
 * what the socket would have delivered (the frame, then struct hv_rx_trailer). */
struct local_queue {
    unsigned char *buf;
    size_t len, cap, head; /* bytes held, allocated, already taken */
    uint32_t count;        /* datagrams held */
};

struct client {
    int fd;
    enum client_kind kind;
    int32_t ifindex; /* 0 = all */
    uint32_t flags;
    uint32_t err_mask;
    uint32_t nfilters;
    struct filt *filters;
    struct can_filter *raw_filters; /* as set, for HV_OP_DESCRIBE */
    uint64_t inode;
    uint32_t nerrfilt; /* filters that landed on the error list (incl. err_mask) */
    uint64_t token;
    uint32_t drops; /* frames lost because this client's queue was full */
    size_t can_slot;
    struct bcm_task *tasks; /* CLIENT_BCM: its cyclic transmissions */
    bool dead;
    bool asks_quiet;           /* a lockstep runner: while one is connected the hub stays hot */
    bool settle_pending;       /* asked HV_OP_QUIET_SETTLED, not answered yet */
    pid_t pid;                 /* the peer's process (SO_PEERCRED), 0 until asked for */
    struct local_queue *local; /* set: routed frames go here, not to the socket */
};

extern int epfd;

/* hub.c */
void mark_dead(struct client *c);
struct iface *iface_by_index(int32_t ifindex);
/* Deliver one frame seen on `it`, sent by `sender` (NULL: from the wire). */
void route(struct iface *it, const struct canfd_frame *frame, size_t size,
           const struct client *sender);

/* bcm.c */
#define BCM_TIMER_TAG (1ull << 32) /* epoll data of a task timer: tag | timerfd */
int bcm_message(struct client *c, const char *msg, size_t len);
void bcm_timer_fired(int tfd);
void bcm_free_tasks(struct client *c);

#endif
