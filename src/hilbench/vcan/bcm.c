/*
 * The transmit side of CAN_BCM (net/can/bcm.c) for the hub: cyclic and
 * one-shot transmissions, timed by a timerfd per task in the hub's epoll.
 * Receive operations (RX_SETUP and friends) are not emulated.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <linux/can/bcm.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/epoll.h>
#include <sys/socket.h>
#include <sys/timerfd.h>
#include <time.h>
#include <unistd.h>

#include "hub.h"

#define BCM_MAX_NFRAMES 256

struct bcm_task {
    struct bcm_task *next;
    struct client *owner;
    int tfd;
    uint32_t flags;
    uint32_t count;
    struct bcm_timeval ival1, ival2;
    canid_t can_id;
    uint32_t nframes, cur;
    size_t fsize; /* CAN_MTU or CANFD_MTU */
    struct canfd_frame *frames;
};

static struct bcm_task **by_timer;
static size_t by_timer_len;

static uint64_t tv_ns(const struct bcm_timeval *t)
{
    return (uint64_t)t->tv_sec * 1000000000ull + (uint64_t)t->tv_usec * 1000ull;
}

static bool tv_bad(const struct bcm_timeval *t)
{
    return t->tv_sec < 0 || t->tv_usec < 0 || t->tv_usec >= 1000000 || t->tv_sec > 400 * 24 * 3600;
}

/* (Re)start the task's timer for its current phase: ival1 while count lasts, then ival2. */
static void bcm_arm(struct bcm_task *t)
{
    uint64_t ns = (t->count && tv_ns(&t->ival1)) ? tv_ns(&t->ival1) : tv_ns(&t->ival2);
    struct itimerspec its;
    memset(&its, 0, sizeof(its));
    its.it_value.tv_sec = (time_t)(ns / 1000000000ull);
    its.it_value.tv_nsec = (long)(ns % 1000000000ull);
    its.it_interval = its.it_value;
    timerfd_settime(t->tfd, 0, &its, NULL);
}

static void bcm_disarm(struct bcm_task *t)
{
    struct itimerspec its;
    memset(&its, 0, sizeof(its));
    timerfd_settime(t->tfd, 0, &its, NULL);
}

static void bcm_send_frame(struct bcm_task *t)
{
    struct iface *it = iface_by_index(t->owner->ifindex);
    if (!it)
        return;
    struct canfd_frame f = t->frames[t->cur];
    if (t->fsize == CANFD_MTU)
        f.flags |= CANFD_FDF;
    /* The BCM socket is the local sender: receivers see MSG_DONTROUTE. */
    route(it, &f, t->fsize, t->owner);
    if (++t->cur >= t->nframes)
        t->cur = 0;
}

/* Queue a BCM message (TX_STATUS, TX_EXPIRED) for the task's socket to read. */
static void bcm_notify(struct bcm_task *t, uint32_t opcode, bool with_frames)
{
    static char buf[sizeof(struct bcm_msg_head) + BCM_MAX_NFRAMES * CANFD_MTU];
    struct bcm_msg_head h = {
        .opcode = opcode,
        .flags = t->flags,
        .count = t->count,
        .ival1 = t->ival1,
        .ival2 = t->ival2,
        .can_id = t->can_id,
        .nframes = with_frames ? t->nframes : 0,
    };
    size_t len = sizeof(h);
    memcpy(buf, &h, sizeof(h));
    for (uint32_t i = 0; with_frames && i < t->nframes; i++, len += t->fsize)
        memcpy(buf + len, &t->frames[i], t->fsize);
    if (send(t->owner->fd, buf, len, MSG_DONTWAIT | MSG_NOSIGNAL) < 0 && errno != EAGAIN)
        mark_dead(t->owner);
}

void bcm_timer_fired(int tfd)
{
    struct bcm_task *t = (size_t)tfd < by_timer_len ? by_timer[tfd] : NULL;
    uint64_t expirations = 0;
    if (!t || read(tfd, &expirations, sizeof(expirations)) != (ssize_t)sizeof(expirations))
        return;
    while (expirations--) {
        if (t->count && tv_ns(&t->ival1)) {
            bcm_send_frame(t);
            if (--t->count == 0) {
                if (t->flags & TX_COUNTEVT)
                    bcm_notify(t, TX_EXPIRED, false);
                if (tv_ns(&t->ival2))
                    bcm_arm(t);
                else
                    bcm_disarm(t);
                return; /* further expirations were of the ival1 timer */
            }
        } else if (tv_ns(&t->ival2)) {
            bcm_send_frame(t);
        } else {
            bcm_disarm(t);
            return;
        }
    }
}

static struct bcm_task *bcm_find(struct client *c, canid_t can_id)
{
    for (struct bcm_task *t = c->tasks; t; t = t->next)
        if (t->can_id == can_id)
            return t;
    return NULL;
}

static void bcm_delete(struct client *c, struct bcm_task *t)
{
    for (struct bcm_task **p = &c->tasks; *p; p = &(*p)->next) {
        if (*p == t) {
            *p = t->next;
            break;
        }
    }
    epoll_ctl(epfd, EPOLL_CTL_DEL, t->tfd, NULL);
    if ((size_t)t->tfd < by_timer_len)
        by_timer[t->tfd] = NULL;
    close(t->tfd);
    free(t->frames);
    free(t);
}

void bcm_free_tasks(struct client *c)
{
    while (c->tasks)
        bcm_delete(c, c->tasks);
}

static struct bcm_task *bcm_new(struct client *c, canid_t can_id)
{
    struct bcm_task *t = calloc(1, sizeof(*t));
    if (!t)
        return NULL;
    t->tfd = timerfd_create(CLOCK_MONOTONIC, TFD_NONBLOCK | TFD_CLOEXEC);
    if (t->tfd < 0) {
        free(t);
        return NULL;
    }
    if ((size_t)t->tfd >= by_timer_len) {
        size_t len = by_timer_len ? by_timer_len : 256;
        while (len <= (size_t)t->tfd)
            len *= 2;
        struct bcm_task **p = realloc(by_timer, len * sizeof(*p));
        if (!p) {
            close(t->tfd);
            free(t);
            return NULL;
        }
        memset(p + by_timer_len, 0, (len - by_timer_len) * sizeof(*p));
        by_timer = p;
        by_timer_len = len;
    }
    struct epoll_event ev = { .events = EPOLLIN, .data.u64 = BCM_TIMER_TAG | (uint32_t)t->tfd };
    if (epoll_ctl(epfd, EPOLL_CTL_ADD, t->tfd, &ev) < 0) {
        close(t->tfd);
        free(t);
        return NULL;
    }
    by_timer[t->tfd] = t;
    t->owner = c;
    t->can_id = can_id;
    t->next = c->tasks;
    c->tasks = t;
    return t;
}

/* Apply one message written to a CAN_BCM socket; returns 0 or an errno as
 * net/can/bcm.c would (RX operations are not emulated). */
int bcm_message(struct client *c, const char *msg, size_t len)
{
    struct bcm_msg_head h;
    if (len < sizeof(h))
        return EINVAL;
    memcpy(&h, msg, sizeof(h));
    size_t fsize = (h.flags & CAN_FD_FRAME) ? CANFD_MTU : CAN_MTU;
    const char *frames = msg + sizeof(h);
    struct bcm_task *t = bcm_find(c, h.can_id);
    struct iface *it = iface_by_index(c->ifindex);
    switch (h.opcode) {
    case TX_SETUP:
    case TX_SEND: {
        if (!it)
            return ENODEV;
        if (h.nframes < 1 || h.nframes > BCM_MAX_NFRAMES ||
            (h.opcode == TX_SEND && h.nframes != 1) || len < sizeof(h) + h.nframes * fsize)
            return EINVAL;
        if (fsize == CANFD_MTU && it->mtu != CANFD_MTU)
            return EINVAL;
        struct canfd_frame *copy = calloc(h.nframes, sizeof(*copy));
        if (!copy)
            return ENOMEM;
        for (uint32_t i = 0; i < h.nframes; i++) {
            memcpy(&copy[i], frames + i * fsize, fsize);
            if (copy[i].len > (fsize == CANFD_MTU ? CANFD_MAX_DLEN : CAN_MAX_DLEN)) {
                free(copy);
                return EINVAL;
            }
            if (h.flags & TX_CP_CAN_ID)
                copy[i].can_id = h.can_id;
        }
        if (h.opcode == TX_SEND) {
            struct bcm_task once = { .owner = c, .nframes = 1, .fsize = fsize, .frames = copy };
            bcm_send_frame(&once);
            free(copy);
            return 0;
        }
        if ((h.flags & SETTIMER) && (tv_bad(&h.ival1) || tv_bad(&h.ival2))) {
            free(copy);
            return EINVAL;
        }
        if (t && h.nframes > t->nframes) {
            free(copy);
            return E2BIG; /* as the kernel: an existing task cannot grow */
        }
        if (!t && !(t = bcm_new(c, h.can_id))) {
            free(copy);
            return ENOMEM;
        }
        free(t->frames);
        t->frames = copy;
        t->nframes = h.nframes;
        t->fsize = fsize;
        if (t->cur >= t->nframes || (h.flags & TX_RESET_MULTI_IDX))
            t->cur = 0;
        t->flags = h.flags;
        if (h.flags & SETTIMER) {
            t->count = h.count;
            t->ival1 = h.ival1;
            t->ival2 = h.ival2;
            if (!tv_ns(&t->ival1) && !tv_ns(&t->ival2))
                bcm_disarm(t);
        }
        if (h.flags & STARTTIMER) {
            if (h.flags & TX_ANNOUNCE) {
                bcm_send_frame(t);
                if (t->count && tv_ns(&t->ival1))
                    t->count--;
            }
            bcm_arm(t);
        }
        return 0;
    }
    case TX_DELETE:
        if (!t)
            return EINVAL;
        bcm_delete(c, t);
        return 0;
    case TX_READ:
        if (!t)
            return EINVAL;
        bcm_notify(t, TX_STATUS, true);
        return 0;
    default:
        return EOPNOTSUPP;
    }
}
