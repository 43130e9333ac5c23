/*
 * hilvcan-hub: the userspace "kernel" for virtual CAN interfaces.
 *
 * One process per namespace directory, single-threaded, epoll. It holds the
 * interfaces, one connection per client CAN socket, and routes every frame
 * to the sockets that would see it under the kernel's CAN_RAW rules
 * (net/can/af_can.c can_rcv_filter + net/can/raw.c raw_rcv).
 *
 * Usage: hilvcan-hub --dir DIR [--bitrate BPS] [--ready-fd N] [--watch-pid PID] [IFACE...]
 *
 * --watch-pid: exit when that process does (the namespace owner), so a
 * killed test run leaves no hub behind.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <signal.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sched.h>
#include <sys/epoll.h>
#include <sys/file.h>
#include <sys/ioctl.h>
#include <linux/sockios.h>
#include <sys/random.h>
#include <sys/resource.h>
#include <sys/signalfd.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <sys/un.h>
#include <time.h>
#include <unistd.h>

#include <linux/can/bcm.h>

#include "hub.h"

#define RX_BUDGET     64        /* packets per client per wakeup, for fairness */
#define CLIENT_SNDBUF (4 << 20) /* frames queued for a slow reader before drops */

static struct iface ifaces[HV_MAX_IFACES];
static struct client **by_fd;
static size_t by_fd_len;
static struct client **can_clients;
static size_t n_can, cap_can;
static uint32_t default_bitrate = HV_DEFAULT_BITRATE;
static int32_t next_ifindex = HV_IFINDEX_BASE;
static uint64_t next_token;
int epfd = -1;
static bool running = true;
static bool reap_needed;    /* some client is marked dead */
static uint32_t kept_total; /* datagrams held in every local queue together */
static char sock_path[PATH_MAX], pid_path[PATH_MAX];
/* The listening socket, the namespace lock, and (the hub process only) its signals and
 * the pidfd of the process it exits with. */
static int listen_fd = -1, lock_fd = -1, signal_fd = -1, owner_fd = -1;

static uint64_t now_ns(clockid_t clk)
{
    struct timespec ts;
    clock_gettime(clk, &ts);
    return (uint64_t)ts.tv_sec * 1000000000ull + (uint64_t)ts.tv_nsec;
}

#ifndef HV_INPROC
static void die(const char *what)
{
    fprintf(stderr, "hilvcan-hub: %s: %s\n", what, strerror(errno));
    exit(1);
}
#endif

void mark_dead(struct client *c)
{
    c->dead = true;
    reap_needed = true;
}

/* ---- interfaces ---- */

struct iface *iface_by_index(int32_t ifindex)
{
    for (int i = 0; i < HV_MAX_IFACES; i++)
        if (ifaces[i].used && ifaces[i].ifindex == ifindex)
            return &ifaces[i];
    return NULL;
}

static struct iface *iface_by_name(const char *name)
{
    for (int i = 0; i < HV_MAX_IFACES; i++)
        if (ifaces[i].used && strncmp(ifaces[i].name, name, sizeof(ifaces[i].name)) == 0)
            return &ifaces[i];
    return NULL;
}

static bool valid_ifname(const char *name)
{
    size_t len = strnlen(name, 16);
    if (len == 0 || len >= 16)
        return false;
    for (size_t i = 0; i < len; i++)
        if (name[i] <= ' ' || name[i] == '/' || name[i] == ':' || name[i] > '~')
            return false;
    return true;
}

static int iface_up(const char *name, uint32_t mtu, uint32_t bitrate, int32_t *ifindex)
{
    if (!valid_ifname(name))
        return EINVAL;
    if (mtu == 0)
        mtu = CANFD_MTU;
    if (mtu != CAN_MTU && mtu != CANFD_MTU)
        return EINVAL;
    struct iface *it = iface_by_name(name);
    if (it) {
        *ifindex = it->ifindex;
        return 0;
    }
    for (int i = 0; i < HV_MAX_IFACES; i++) {
        if (ifaces[i].used)
            continue;
        it = &ifaces[i];
        memset(it, 0, sizeof(*it));
        it->used = true;
        memcpy(it->name, name, strnlen(name, 15));
        it->ifindex = ++next_ifindex;
        it->mtu = mtu;
        it->bitrate = bitrate ? bitrate : default_bitrate;
        *ifindex = it->ifindex;
        return 0;
    }
    return ENOSPC;
}

/*
 * Frame length on the wire in bits, counted at the nominal bitrate.
 * Classic frames use the worst-case bit-stuffing formula (an 8-byte
 * standard frame is 135 bits, 0.27 ms at 500 kbit/s). CAN FD frames are
 * approximate: the data phase of a BRS frame is assumed to run at 4x the
 * nominal rate.
 */
static uint64_t frame_bits(const struct canfd_frame *f, bool fd)
{
    bool eff = f->can_id & CAN_EFF_FLAG;
    uint32_t n = f->len;
    if (!fd) {
        if (f->can_id & CAN_RTR_FLAG)
            n = 0;
        if (n > CAN_MAX_DLEN)
            n = CAN_MAX_DLEN;
        if (eff)
            return 8 * n + 67 + (54 + 8 * n - 1) / 4;
        return 8 * n + 47 + (34 + 8 * n - 1) / 4;
    }
    if (n > CANFD_MAX_DLEN)
        n = CANFD_MAX_DLEN;
    uint64_t arb = eff ? 41 : 22;
    uint64_t crc = n <= 16 ? 17 : 21;
    uint64_t data = 4 + 8 * n + crc + crc / 4 + 4; /* dlc, data, crc, fixed stuff, stuff count */
    data += (8 * n) / 5;                           /* dynamic stuffing estimate */
    uint64_t tail = 13;                            /* delimiters, ack, eof, ifs */
    if (f->flags & CANFD_BRS)
        data = (data + 3) / 4;
    return arb + arb / 5 + data + tail;
}

static void account(struct iface *it, uint64_t bits)
{
    uint64_t epoch = now_ns(CLOCK_MONOTONIC) / LOAD_BUCKET_NS;
    size_t b = epoch % LOAD_BUCKETS;
    if (it->bucket_epoch[b] != epoch) {
        it->bucket_epoch[b] = epoch;
        it->bucket_bits[b] = 0;
    }
    it->bucket_bits[b] += bits;
    if (it->bucket_bits[b] > it->peak_bits)
        it->peak_bits = it->bucket_bits[b];
    it->bits += bits;
    it->frames++;
}

static uint64_t recent_bits(const struct iface *it)
{
    uint64_t epoch = now_ns(CLOCK_MONOTONIC) / LOAD_BUCKET_NS;
    uint64_t sum = 0;
    for (size_t b = 0; b < LOAD_BUCKETS; b++)
        if (it->bucket_epoch[b] + LOAD_BUCKETS > epoch && it->bucket_epoch[b] <= epoch)
            sum += it->bucket_bits[b];
    return sum;
}

/* ---- clients ---- */

static void set_filters(struct client *c, const struct hv_sockopts *o, const struct can_filter *f)
{
    free(c->filters);
    free(c->raw_filters);
    c->filters = NULL;
    c->raw_filters = NULL;
    c->flags = o->flags;
    c->err_mask = o->err_mask & CAN_ERR_MASK;
    c->nfilters = o->nfilters;
    c->nerrfilt = 0;
    if (o->nfilters) {
        c->filters = calloc(o->nfilters, sizeof(*c->filters));
        c->raw_filters = calloc(o->nfilters, sizeof(*c->raw_filters));
    }
    if (o->nfilters && (!c->filters || !c->raw_filters)) {
        c->nfilters = 0;
        return;
    }
    if (o->nfilters)
        memcpy(c->raw_filters, f, o->nfilters * sizeof(*f));
    /* Normalise as can_rcv_list_find() does at registration time. */
    for (uint32_t i = 0; i < o->nfilters; i++) {
        uint32_t id = f[i].can_id, mask = f[i].can_mask;
        struct filt *d = &c->filters[i];
        d->inv = id & CAN_INV_FILTER;
        if (mask & CAN_ERR_FLAG) {
            d->err = true;
            d->mask = mask & CAN_ERR_MASK;
            c->nerrfilt++;
            continue;
        }
        if ((mask & CAN_EFF_FLAG) && !(id & CAN_EFF_FLAG))
            mask &= CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG;
        d->id = id & mask;
        d->mask = mask;
    }
}

/* Number of this socket's receivers (filters) that match can_id. */
static uint32_t filter_matches(const struct client *c, uint32_t can_id)
{
    uint32_t m = 0;
    if (can_id & CAN_ERR_FLAG) {
        if (c->err_mask && (can_id & c->err_mask))
            m++;
        for (uint32_t i = 0; i < c->nfilters; i++)
            if (c->filters[i].err && (can_id & c->filters[i].mask))
                m++;
        return m;
    }
    for (uint32_t i = 0; i < c->nfilters; i++) {
        const struct filt *f = &c->filters[i];
        if (f->err)
            continue;
        bool hit = (can_id & f->mask) == f->id;
        /* An inverted filter with an empty mask never matches (RX_INV list). */
        if (f->inv ? !hit : hit)
            m++;
    }
    return m;
}

static bool wants(const struct client *c, uint32_t can_id)
{
    uint32_t m = filter_matches(c, can_id);
    if (m == 0)
        return false;
    if (!(c->flags & HV_OPT_JOIN_FILTERS) || c->nfilters <= 1)
        return true;
    return m >= c->nfilters;
}

/* Connections that asked HV_OP_QUIET and are still open (lockstep runners). */
static int quiet_askers;
/* How long the hub keeps spinning after its last event while one is attached. */
#define HOT_SPIN_NS 5000000ULL
/* A yield that returns later than this gave the core to someone who needed it (another
 * run on a busy machine): spinning there costs the others whole time slices, so the
 * hub sleeps between events for CONTENDED_COLD_NS before it tries spinning again. */
#define CONTENDED_YIELD_NS 200000ULL
#define CONTENDED_COLD_NS  20000000ULL

/* Connections with an HV_OP_QUIET_SETTLED ask waiting for its answer. */
static int settles_pending;

static void client_close(struct client *c)
{
    bcm_free_tasks(c);
    if (c->asks_quiet)
        quiet_askers--;
    if (c->settle_pending)
        settles_pending--;
    if (c->kind == CLIENT_CAN) {
        size_t s = c->can_slot;
        can_clients[s] = can_clients[--n_can];
        can_clients[s]->can_slot = s;
    }
    epoll_ctl(epfd, EPOLL_CTL_DEL, c->fd, NULL);
    close(c->fd);
    by_fd[c->fd] = NULL;
    free(c->filters);
    free(c->raw_filters);
    if (c->local) {
        kept_total -= c->local->count;
        free(c->local->buf);
    }
    free(c->local);
    free(c);
}

static struct client *client_new(int fd)
{
    if ((size_t)fd >= by_fd_len) {
        size_t len = by_fd_len ? by_fd_len : 256;
        while (len <= (size_t)fd)
            len *= 2;
        struct client **p = realloc(by_fd, len * sizeof(*p));
        if (!p)
            return NULL;
        memset(p + by_fd_len, 0, (len - by_fd_len) * sizeof(*p));
        by_fd = p;
        by_fd_len = len;
    }
    struct client *c = calloc(1, sizeof(*c));
    if (!c)
        return NULL;
    c->fd = fd;
    c->kind = CLIENT_PENDING;
    by_fd[fd] = c;
    return c;
}

/* Random, so a token kept across a hub restart can never name another socket. */
static uint64_t new_token(void)
{
    uint64_t t = 0;
    while (t == 0)
        if (getrandom(&t, sizeof(t), 0) != (ssize_t)sizeof(t))
            t = now_ns(CLOCK_REALTIME) ^ ((uint64_t)getpid() << 40) ^ ++next_token;
    return t;
}

static int make_can_client(struct client *c)
{
    if (n_can == cap_can) {
        size_t cap = cap_can ? cap_can * 2 : 64;
        struct client **p = realloc(can_clients, cap * sizeof(*p));
        if (!p)
            return ENOMEM;
        can_clients = p;
        cap_can = cap;
    }
    c->kind = CLIENT_CAN;
    c->can_slot = n_can;
    can_clients[n_can++] = c;
    c->token = new_token();
    return 0;
}

/* ---- routing ---- */

/* Datagrams a local queue holds at most: a reader that stopped taking loses frames, as a
 * socket whose receive buffer is full does (never reached by a lockstep run, which takes
 * them at every settle). */
#define HV_LOCAL_QUEUE_MAX 65536

/* Append one datagram (the iovecs, concatenated) to `q`; -1 when it is full. */
static int local_put(struct local_queue *q, const struct iovec *iov, int n)
{
    size_t size = 0;
    for (int i = 0; i < n; i++)
        size += iov[i].iov_len;
    if (q->count >= HV_LOCAL_QUEUE_MAX)
        return -1;
    size_t need = q->len + sizeof(uint32_t) + size;
    if (q->head && (q->head == q->len || need > q->cap)) {
        /* What was taken is given back before the buffer grows: a reader that always
         * leaves some behind must not make it grow for ever. */
        memmove(q->buf, q->buf + q->head, q->len - q->head);
        q->len -= q->head;
        need -= q->head;
        q->head = 0;
    }
    if (need > q->cap) {
        size_t cap = q->cap ? q->cap : 4096;
        while (cap < need)
            cap *= 2;
        unsigned char *buf = realloc(q->buf, cap);
        if (!buf)
            return -1;
        q->buf = buf;
        q->cap = cap;
    }
    uint32_t len = (uint32_t)size;
    memcpy(q->buf + q->len, &len, sizeof(len));
    q->len += sizeof(len);
    for (int i = 0; i < n; i++) {
        memcpy(q->buf + q->len, iov[i].iov_base, iov[i].iov_len);
        q->len += iov[i].iov_len;
    }
    q->count++;
    kept_total++;
    return 0;
}

void route(struct iface *it, const struct canfd_frame *frame, size_t size,
           const struct client *sender)
{
    bool fd = size == CANFD_MTU;
    account(it, frame_bits(frame, fd));
    /* CAN_RAW_LOOPBACK off: the frame only goes to the wire, and vcan has none. */
    if (sender && !(sender->flags & HV_OPT_LOOPBACK))
        return;
    struct hv_rx_trailer tr = {
        .ts_ns = now_ns(CLOCK_REALTIME),
        .ifindex = it->ifindex,
        .flags = 0,
    };
    struct iovec iov[2] = {
        { .iov_base = (void *)frame, .iov_len = size },
        { .iov_base = &tr, .iov_len = sizeof(tr) },
    };
    struct msghdr mh = { .msg_iov = iov, .msg_iovlen = 2 };
    for (size_t i = 0; i < n_can; i++) {
        struct client *r = can_clients[i];
        if (r->dead || (r->ifindex != 0 && r->ifindex != it->ifindex))
            continue;
        if (r == sender && !(r->flags & HV_OPT_RECV_OWN))
            continue;
        if (fd && !(r->flags & HV_OPT_FD_FRAMES))
            continue;
        if (!wants(r, frame->can_id))
            continue;
        tr.flags = (sender ? MSG_DONTROUTE : 0) | (r == sender ? MSG_CONFIRM : 0);
        tr.drops = r->drops;
        if (r->local) {
            if (local_put(r->local, iov, 2) < 0) {
                it->drops++;
                r->drops++;
            }
            continue;
        }
        if (sendmsg(r->fd, &mh, MSG_DONTWAIT | MSG_NOSIGNAL) < 0) {
            if (errno == EAGAIN || errno == ENOBUFS) {
                /* A slow reader loses frames, as with a full rcvbuf. */
                it->drops++;
                r->drops++;
            } else {
                mark_dead(r);
            }
        }
    }
}

/* ---- requests ---- */

static void reply(int fd, int err, int32_t ifindex, uint32_t mtu, uint64_t token)
{
    struct hv_reply r = {
        .hdr = { HV_MAGIC, HV_OP_REPLY },
        .err = err,
        .ifindex = ifindex,
        .mtu = mtu,
        .token = token,
    };
    if (send(fd, &r, sizeof(r), MSG_DONTWAIT | MSG_NOSIGNAL) < 0 && errno != EPIPE)
        fprintf(stderr, "hilvcan-hub: reply: %s\n", strerror(errno));
}

static bool opts_ok(const struct hv_sockopts *o, size_t avail)
{
    return o->nfilters <= HV_MAX_FILTERS && avail >= o->nfilters * sizeof(struct can_filter);
}

static void send_list(int fd)
{
    char buf[sizeof(struct hv_reply) + HV_MAX_IFACES * sizeof(struct hv_iface_info)];
    struct hv_reply *r = (struct hv_reply *)buf;
    struct hv_iface_info *info = (struct hv_iface_info *)(buf + sizeof(*r));
    int n = 0;
    memset(buf, 0, sizeof(buf));
    for (int i = 0; i < HV_MAX_IFACES; i++) {
        const struct iface *it = &ifaces[i];
        if (!it->used)
            continue;
        struct hv_iface_info *d = &info[n++];
        memcpy(d->name, it->name, sizeof(d->name));
        d->ifindex = it->ifindex;
        d->mtu = it->mtu;
        d->bitrate = it->bitrate;
        for (size_t k = 0; k < n_can; k++)
            if (can_clients[k]->ifindex == it->ifindex || can_clients[k]->ifindex == 0)
                d->clients++;
        d->frames = it->frames;
        d->bits = it->bits;
        d->drops = it->drops;
        d->recent_bits = recent_bits(it);
        d->window_ns = LOAD_BUCKETS * LOAD_BUCKET_NS;
        d->peak_bits = it->peak_bits;
        d->bucket_ns = LOAD_BUCKET_NS;
    }
    r->hdr.magic = HV_MAGIC;
    r->hdr.op = HV_OP_REPLY;
    r->ifindex = n;
    size_t len = sizeof(*r) + (size_t)n * sizeof(*info);
    if (send(fd, buf, len, MSG_DONTWAIT | MSG_NOSIGNAL) < 0 && errno != EPIPE)
        fprintf(stderr, "hilvcan-hub: list reply: %s\n", strerror(errno));
}

static void iface_down(struct iface *it)
{
    /* As after NETDEV_UNREGISTER: bound sockets get ENODEV once and are then
     * unbound, free to bind again. The notice queues behind their frames. */
    struct hv_hdr gone = { HV_MAGIC, HV_OP_GONE };
    for (size_t i = 0; i < n_can; i++) {
        struct client *c = can_clients[i];
        if (c->ifindex != it->ifindex)
            continue;
        c->ifindex = HV_IFINDEX_TXONLY;
        if (send(c->fd, &gone, sizeof(gone), MSG_DONTWAIT | MSG_NOSIGNAL) < 0)
            mark_dead(c); /* queue full or peer gone: closing tells it just as well */
    }
    it->used = false;
}

static pid_t peer_pid(int fd)
{
    struct ucred cred;
    socklen_t len = sizeof(cred);
    return getsockopt(fd, SOL_SOCKET, SO_PEERCRED, &cred, &len) == 0 ? cred.pid : -1;
}

/* Connections other than `asker` with a frame queued either way. Single-threaded hub:
 * no frame is half-routed while this runs, so a frame is in flight iff it sits unread
 * in some socket queue. SIOCINQ on our end: the client sent it, we have not read it;
 * SIOCOUTQ on our end: we sent it, the client has not read it (AF_UNIX charges queued
 * skbs to the sender). With `own` > 0, frames queued to that process's sockets (the
 * asker's) do not count: it drains them itself. `idle`: epoll has just found nothing
 * readable, so every SIOCINQ is 0 and only the out-queues need asking. */
static int32_t busy_connections(const struct client *asker, pid_t own, bool idle)
{
    int32_t busy = 0;
    for (size_t i = 0; i < by_fd_len; i++) {
        struct client *o = by_fd[i];
        int inq = 0, outq = 0;
        if (!o || o == asker || o->dead)
            continue;
        if (own > 0) {
            if (!o->pid)
                o->pid = peer_pid(o->fd);
            /* Frames to the asker's own sockets are its to drain; and when epoll has just
             * said nothing is readable, nothing is unread on our side either. */
            if (o->pid == own && idle)
                continue;
        }
        if ((!idle && ioctl(o->fd, SIOCINQ, &inq) != 0) || ioctl(o->fd, SIOCOUTQ, &outq) != 0)
            continue;
        if (own > 0 && o->pid == own)
            outq = 0;
        if (inq > 0 || outq > 0)
            busy++;
    }
    return busy;
}

/* Answer every waiting HV_OP_QUIET_SETTLED ask (the hub has nothing left to read, or
 * gave up waiting for that after HV_SETTLE_PASSES passes). */
static void answer_settles(bool idle)
{
    for (size_t i = 0; i < by_fd_len && settles_pending > 0; i++) {
        struct client *c = by_fd[i];
        if (!c || !c->settle_pending)
            continue;
        c->settle_pending = false;
        settles_pending--;
        if (c->dead)
            continue;
        int32_t busy = busy_connections(c, c->pid, idle);
        reply(c->fd, busy ? EBUSY : 0, busy, 0, 0);
    }
}

/* Handle the first packet of a connection. Returns false to close it. */
static bool handle_request(struct client *c, const char *buf, size_t len)
{
    const struct hv_hdr *h = (const struct hv_hdr *)buf;
    if (len < sizeof(*h) || h->magic != HV_MAGIC)
        return false;
    switch (h->op) {
    case HV_OP_BIND: {
        const struct hv_bind_req *b = (const struct hv_bind_req *)buf;
        if (len < sizeof(*b) || !opts_ok(&b->opts, len - sizeof(*b))) {
            reply(c->fd, EINVAL, 0, 0, 0);
            return false;
        }
        bool specific = b->ifindex != 0 && b->ifindex != HV_IFINDEX_TXONLY;
        const struct iface *it = specific ? iface_by_index(b->ifindex) : NULL;
        int err = make_can_client(c);
        if (err) {
            reply(c->fd, err, 0, 0, 0);
            return false;
        }
        set_filters(c, &b->opts, (const struct can_filter *)(b + 1));
        c->inode = b->inode;
        if (specific && !it) {
            c->ifindex = HV_IFINDEX_TXONLY; /* still a socket, just not bound */
            reply(c->fd, ENODEV, c->ifindex, 0, c->token);
            return true;
        }
        c->ifindex = b->ifindex;
        reply(c->fd, 0, c->ifindex, it ? it->mtu : CANFD_MTU, c->token);
        return true;
    }
    case HV_OP_DESCRIBE: {
        const struct hv_describe_req *q = (const struct hv_describe_req *)buf;
        struct client *t = NULL;
        for (size_t i = 0; len >= sizeof(*q) && q->inode && i < n_can && !t; i++)
            if (can_clients[i]->inode == q->inode && !can_clients[i]->dead)
                t = can_clients[i];
        if (!t) {
            reply(c->fd, ENOENT, 0, 0, 0);
            return false;
        }
        static char out[sizeof(struct hv_reply) + sizeof(struct hv_sockopts) +
                        HV_MAX_FILTERS * sizeof(struct can_filter)];
        const struct iface *it = t->ifindex > 0 ? iface_by_index(t->ifindex) : NULL;
        struct hv_reply r = { .hdr = { HV_MAGIC, HV_OP_REPLY },
                              .ifindex = t->ifindex,
                              .mtu = it ? it->mtu : CANFD_MTU,
                              .token = t->token };
        struct hv_sockopts o = { .flags = t->flags,
                                 .err_mask = t->err_mask,
                                 .nfilters = t->nfilters };
        memcpy(out, &r, sizeof(r));
        memcpy(out + sizeof(r), &o, sizeof(o));
        size_t flen = t->nfilters * sizeof(struct can_filter);
        if (flen)
            memcpy(out + sizeof(r) + sizeof(o), t->raw_filters, flen);
        if (send(c->fd, out, sizeof(r) + sizeof(o) + flen, MSG_DONTWAIT | MSG_NOSIGNAL) < 0 &&
            errno != EPIPE)
            fprintf(stderr, "hilvcan-hub: describe reply: %s\n", strerror(errno));
        return false;
    }
    case HV_OP_REBIND: {
        const struct hv_rebind_req *q = (const struct hv_rebind_req *)buf;
        if (len < sizeof(*q) || !opts_ok(&q->opts, len - sizeof(*q))) {
            reply(c->fd, EINVAL, 0, 0, 0);
            return false;
        }
        struct client *target = NULL;
        for (size_t i = 0; i < n_can && !target; i++)
            if (can_clients[i]->token == q->token && !can_clients[i]->dead)
                target = can_clients[i];
        if (!target) {
            reply(c->fd, HV_ERR_UNKNOWN_TOKEN, 0, 0, 0);
            return false;
        }
        const struct iface *it = q->ifindex ? iface_by_index(q->ifindex) : NULL;
        if (q->ifindex < 0 || (q->ifindex && !it)) {
            reply(c->fd, ENODEV, 0, 0, q->token); /* the old binding stays, as in raw_bind() */
            return false;
        }
        target->ifindex = q->ifindex;
        set_filters(target, &q->opts, (const struct can_filter *)(q + 1));
        reply(c->fd, 0, target->ifindex, it ? it->mtu : CANFD_MTU, q->token);
        return false;
    }
    case HV_OP_SETOPT: {
        const struct hv_setopt_req *s = (const struct hv_setopt_req *)buf;
        if (len < sizeof(*s) || !opts_ok(&s->opts, len - sizeof(*s))) {
            reply(c->fd, EINVAL, 0, 0, 0);
            return false;
        }
        for (size_t i = 0; i < n_can; i++) {
            if (can_clients[i]->token != s->token)
                continue;
            set_filters(can_clients[i], &s->opts, (const struct can_filter *)(s + 1));
            reply(c->fd, 0, can_clients[i]->ifindex, 0, s->token);
            return false;
        }
        reply(c->fd, HV_ERR_UNKNOWN_TOKEN, 0, 0, 0);
        return false;
    }
    case HV_OP_LIST:
        send_list(c->fd);
        return false;
    case HV_OP_UP:
    case HV_OP_DOWN: {
        const struct hv_iface_req *q = (const struct hv_iface_req *)buf;
        char name[16] = { 0 };
        if (len < sizeof(*q)) {
            reply(c->fd, EINVAL, 0, 0, 0);
            return false;
        }
        memcpy(name, q->name, 15);
        if (h->op == HV_OP_UP) {
            int32_t ifindex = 0;
            int err = iface_up(name, q->mtu, q->bitrate, &ifindex);
            reply(c->fd, err, ifindex, 0, 0);
        } else {
            struct iface *it = iface_by_name(name);
            if (it)
                iface_down(it);
            reply(c->fd, it ? 0 : ENODEV, 0, 0, 0);
        }
        return false;
    }
    case HV_OP_INJECT: {
        const struct hv_inject_req *q = (const struct hv_inject_req *)buf;
        size_t fsize = len >= sizeof(*q) ? len - sizeof(*q) : 0;
        struct iface *it = len >= sizeof(*q) ? iface_by_index(q->ifindex) : NULL;
        if (!it) {
            reply(c->fd, ENODEV, 0, 0, 0);
            return false;
        }
        if (fsize != CAN_MTU && !(fsize == CANFD_MTU && it->mtu == CANFD_MTU)) {
            reply(c->fd, EINVAL, 0, 0, 0);
            return false;
        }
        struct canfd_frame f;
        memcpy(&f, q + 1, fsize);
        if (fsize == CANFD_MTU)
            f.flags |= CANFD_FDF;
        route(it, &f, fsize, NULL);
        reply(c->fd, 0, it->ifindex, 0, 0);
        return false;
    }
    case HV_OP_BCM_BIND: {
        const struct hv_bind_req *b = (const struct hv_bind_req *)buf;
        const struct iface *it = len >= sizeof(*b) ? iface_by_index(b->ifindex) : NULL;
        if (!it) {
            reply(c->fd, ENODEV, 0, 0, 0);
            return false;
        }
        c->kind = CLIENT_BCM;
        c->ifindex = b->ifindex;
        c->flags = HV_OPT_LOOPBACK; /* BCM frames loop back to local sockets */
        c->token = new_token();
        reply(c->fd, 0, c->ifindex, it->mtu, c->token);
        return true;
    }
    case HV_OP_BCM_MSG: {
        const struct hv_bcm_req *q = (const struct hv_bcm_req *)buf;
        struct client *owner = NULL;
        for (size_t i = 0; len >= sizeof(*q) && i < by_fd_len && !owner; i++)
            if (by_fd[i] && by_fd[i]->kind == CLIENT_BCM && by_fd[i]->token == q->token &&
                !by_fd[i]->dead)
                owner = by_fd[i];
        int err =
            owner ? bcm_message(owner, buf + sizeof(*q), len - sizeof(*q)) : HV_ERR_UNKNOWN_TOKEN;
        reply(c->fd, err, 0, 0, 0);
        return false;
    }
    case HV_OP_QUIET: {
        if (!c->asks_quiet) {
            c->asks_quiet = true;
            quiet_askers++;
        }
        int32_t busy = busy_connections(c, 0, false);
        reply(c->fd, busy ? EBUSY : 0, busy, 0, 0);
        return true;
    }
    case HV_OP_QUIET_SETTLED:
        if (!c->asks_quiet) {
            c->asks_quiet = true;
            quiet_askers++;
        }
        if (!c->pid)
            c->pid = peer_pid(c->fd);
        if (!c->settle_pending) {
            c->settle_pending = true;
            settles_pending++;
        }
        return true; /* answered by answer_settles() once nothing is left to read */
    case HV_OP_SHUTDOWN:
        reply(c->fd, 0, 0, 0, 0);
        running = false;
        return false;
    default:
        return false;
    }
}

/* A frame from a bound CAN socket. The preload has already checked sizes. */
static void handle_frame(struct client *c, const char *buf, size_t len)
{
    int32_t ifindex = c->ifindex;
    if (len == sizeof(struct hv_sendto_hdr) + CAN_MTU ||
        len == sizeof(struct hv_sendto_hdr) + CANFD_MTU) {
        const struct hv_sendto_hdr *h = (const struct hv_sendto_hdr *)buf;
        if (h->magic != HV_MAGIC)
            return;
        ifindex = h->ifindex;
        buf += sizeof(*h);
        len -= sizeof(*h);
    } else if (len != CAN_MTU && len != CANFD_MTU) {
        return;
    }
    struct iface *it = ifindex ? iface_by_index(ifindex) : NULL;
    if (!it)
        return;
    if (len == CANFD_MTU && (it->mtu != CANFD_MTU || !(c->flags & HV_OPT_FD_FRAMES)))
        return;
    struct canfd_frame f;
    memcpy(&f, buf, len);
    if (len == CANFD_MTU)
        f.flags |= CANFD_FDF; /* as can_send() marks every CAN FD frame since Linux 6.2 */
    route(it, &f, len, c);
}

static void client_readable(struct client *c)
{
    /* Big enough for a bind with HV_MAX_FILTERS filters. */
    static char buf[sizeof(struct hv_bcm_req) + sizeof(struct bcm_msg_head) + 256 * CANFD_MTU + 64];
    for (int i = 0; i < RX_BUDGET && !c->dead; i++) {
        ssize_t n = recv(c->fd, buf, sizeof(buf), MSG_DONTWAIT);
        if (n < 0) {
            if (errno != EAGAIN && errno != EINTR)
                mark_dead(c);
            break;
        }
        if (n == 0) {
            mark_dead(c);
            break;
        }
        if (c->kind == CLIENT_PENDING) {
            if (!handle_request(c, buf, (size_t)n))
                mark_dead(c);
            break;
        }
        if (c->kind == CLIENT_CAN)
            handle_frame(c, buf, (size_t)n); /* BCM sockets speak through HV_OP_BCM_MSG */
    }
}

static void reap_dead(void)
{
    reap_needed = false;
    for (size_t i = 0; i < by_fd_len; i++)
        if (by_fd[i] && by_fd[i]->dead)
            client_close(by_fd[i]);
}

/* ---- startup ---- */

/* Give up the namespace lock (after a failed open, or when the hub closes). */
static void release_lock(void)
{
    if (lock_fd >= 0)
        close(lock_fd);
    lock_fd = -1;
}

/* The listening socket in `dir`, holding the namespace lock (lock_fd). -1 on failure, with
 * errno set (EWOULDBLOCK: another hub holds the lock), `why` naming what failed and the
 * lock released, so that the process may try again. */
static int open_listener(const char *dir, const char **why)
{
    char lock_path[PATH_MAX];
    *why = dir;
    if (snprintf(sock_path, sizeof(sock_path), "%s/%s", dir, HV_SOCK_NAME) >=
        (int)sizeof(struct sockaddr_un) - 2) {
        errno = ENAMETOOLONG;
        return -1;
    }
    snprintf(pid_path, sizeof(pid_path), "%s/%s", dir, HV_PID_NAME);
    snprintf(lock_path, sizeof(lock_path), "%s/%s", dir, HV_LOCK_NAME);
    int lock = open(lock_path, O_RDWR | O_CREAT | O_CLOEXEC, 0600);
    if (lock < 0)
        return -1;
    /* The lock lives as long as the hub: a killed hub releases it, so whoever gets it
     * next may remove the stale socket. */
    if (flock(lock, LOCK_EX | LOCK_NB) < 0) {
        int err = errno;
        close(lock);
        errno = err;
        *why = "flock";
        return -1;
    }
    lock_fd = lock;
    unlink(sock_path);
    int fd = socket(AF_UNIX, SOCK_SEQPACKET | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    *why = sock_path;
    if (fd < 0) {
        int err = errno;
        release_lock();
        errno = err;
        return -1;
    }
    struct sockaddr_un sa = { .sun_family = AF_UNIX };
    memcpy(sa.sun_path, sock_path, strlen(sock_path));
    FILE *pf = NULL;
    if (bind(fd, (struct sockaddr *)&sa, sizeof(sa)) < 0 || listen(fd, 1024) < 0 ||
        !(pf = fopen(pid_path, "w"))) {
        int err = errno;
        close(fd);
        unlink(sock_path);
        release_lock();
        errno = err;
        return -1;
    }
    fprintf(pf, "%d\n", (int)getpid());
    fclose(pf);
    return fd;
}

static void accept_all(int lfd)
{
    for (;;) {
        int fd = accept4(lfd, NULL, NULL, SOCK_NONBLOCK | SOCK_CLOEXEC);
        if (fd < 0) {
            if (errno != EAGAIN && errno != EINTR && errno != ECONNABORTED)
                fprintf(stderr, "hilvcan-hub: accept: %s\n", strerror(errno));
            return;
        }
        int sz = CLIENT_SNDBUF;
        if (setsockopt(fd, SOL_SOCKET, SO_SNDBUFFORCE, &sz, sizeof(sz)) < 0)
            setsockopt(fd, SOL_SOCKET, SO_SNDBUF, &sz, sizeof(sz));
        struct client *c = client_new(fd);
        struct epoll_event ev = { .events = EPOLLIN, .data.u64 = (uint64_t)fd };
        if (!c || epoll_ctl(epfd, EPOLL_CTL_ADD, fd, &ev) < 0) {
            if (c)
                by_fd[fd] = NULL;
            free(c);
            close(fd);
        }
    }
}

/* Handle what one epoll_wait returned. */
static void dispatch(const struct epoll_event *events, int n)
{
    for (int i = 0; i < n; i++) {
        if (events[i].data.u64 & BCM_TIMER_TAG) {
            bcm_timer_fired((int)(uint32_t)events[i].data.u64);
            continue;
        }
        int fd = events[i].data.fd;
        if (fd == listen_fd) {
            accept_all(listen_fd);
        } else if (fd == signal_fd || fd == owner_fd) {
            running = false;
        } else if ((size_t)fd < by_fd_len && by_fd[fd]) {
            struct client *c = by_fd[fd];
            if (events[i].events & EPOLLIN)
                client_readable(c);
            else if (events[i].events & (EPOLLHUP | EPOLLERR))
                mark_dead(c);
        }
    }
    if (reap_needed)
        reap_dead();
}

#ifndef HV_INPROC
static void usage(void)
{
    fprintf(stderr, "usage: hilvcan-hub --dir DIR [--bitrate BPS] [--ready-fd N] [--watch-pid PID] "
                    "[IFACE...]\n");
    exit(2);
}

int main(int argc, char **argv)
{
    const char *dir = NULL;
    int ready_fd = -1;
    long watch_pid = 0;
    int first_iface = argc;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--dir") == 0 && i + 1 < argc) {
            dir = argv[++i];
        } else if (strcmp(argv[i], "--bitrate") == 0 && i + 1 < argc) {
            char *end;
            unsigned long v = strtoul(argv[++i], &end, 10);
            if (*end || v == 0 || v > 20000000) {
                fprintf(stderr, "hilvcan-hub: --bitrate must be 1..20000000 bit/s, got %s\n",
                        argv[i]);
                return 2;
            }
            default_bitrate = (uint32_t)v;
        } else if (strcmp(argv[i], "--ready-fd") == 0 && i + 1 < argc) {
            ready_fd = atoi(argv[++i]);
        } else if (strcmp(argv[i], "--watch-pid") == 0 && i + 1 < argc) {
            watch_pid = strtol(argv[++i], NULL, 10);
        } else if (argv[i][0] == '-') {
            usage();
        } else {
            first_iface = i;
            break;
        }
    }
    if (!dir)
        usage();
    if (mkdir(dir, 0700) < 0 && errno != EEXIST)
        die(dir);
    /* Frames wait for this process where the kernel would route them at
     * once; a little priority keeps that wait short on a busy machine. It
     * is mostly asleep, and without the privilege this is a no-op. */
    if (setpriority(PRIO_PROCESS, 0, -5) < 0 && errno != EACCES && errno != EPERM)
        fprintf(stderr, "hilvcan-hub: setpriority: %s\n", strerror(errno));
    signal(SIGPIPE, SIG_IGN);
    sigset_t mask;
    sigemptyset(&mask);
    sigaddset(&mask, SIGTERM);
    sigaddset(&mask, SIGINT);
    sigaddset(&mask, SIGHUP);
    sigprocmask(SIG_BLOCK, &mask, NULL);
    int sfd = signalfd(-1, &mask, SFD_NONBLOCK | SFD_CLOEXEC);
    if (sfd < 0)
        die("signalfd");

    for (int i = first_iface; i < argc; i++) {
        int32_t ifindex;
        if (iface_up(argv[i], 0, 0, &ifindex)) {
            fprintf(
                stderr,
                "hilvcan-hub: bad interface name '%s' (1-15 printable characters, no '/' or ':')\n",
                argv[i]);
            return 2;
        }
    }
    const char *why;
    listen_fd = open_listener(dir, &why);
    if (listen_fd < 0) {
        if (errno == ENAMETOOLONG) {
            fprintf(stderr,
                    "hilvcan-hub: --dir %s is too long for a unix socket path; use a shorter "
                    "directory\n",
                    dir);
            return 2;
        }
        if (errno == EWOULDBLOCK) {
            fprintf(stderr, "hilvcan-hub: a hub is already running in %s\n", dir);
            return 3;
        }
        die(why);
    }
    epfd = epoll_create1(EPOLL_CLOEXEC);
    if (epfd < 0)
        die("epoll_create1");
    struct epoll_event ev = { .events = EPOLLIN, .data.u64 = (uint64_t)listen_fd };
    epoll_ctl(epfd, EPOLL_CTL_ADD, listen_fd, &ev);
    signal_fd = sfd;
    ev.data.u64 = (uint64_t)sfd;
    epoll_ctl(epfd, EPOLL_CTL_ADD, sfd, &ev);
    if (watch_pid > 0) {
        /* A pidfd becomes readable when the process exits. */
        owner_fd = (int)syscall(SYS_pidfd_open, (pid_t)watch_pid, 0);
        if (owner_fd < 0) {
            if (errno == ESRCH)
                return 0; /* the owner is already gone */
            fprintf(stderr, "hilvcan-hub: pidfd_open(%ld): %s; not watching it\n", watch_pid,
                    strerror(errno));
        } else {
            ev.data.u64 = (uint64_t)owner_fd;
            epoll_ctl(epfd, EPOLL_CTL_ADD, owner_fd, &ev);
        }
    }
    if (ready_fd >= 0) {
        dprintf(ready_fd, "ready %d\n", (int)getpid());
        close(ready_fd);
    }

    struct epoll_event events[64];
    uint64_t last_event_ns = now_ns(CLOCK_MONOTONIC);
    uint64_t cold_until_ns = 0; /* no hot spinning before this (a contended machine) */
    int settle_passes = 0;
    while (running) {
        int n = epoll_wait(epfd, events, 64, quiet_askers > 0 || settles_pending ? 0 : -1);
        if (n == 0 && settles_pending) {
            answer_settles(true); /* everything readable has been routed */
            settle_passes = 0;
            last_event_ns = now_ns(CLOCK_MONOTONIC);
            continue;
        }
        if (n > 0 && settles_pending && ++settle_passes >= HV_SETTLE_PASSES) {
            answer_settles(false); /* a client that never stops sending: "busy" */
            settle_passes = 0;
        }
        if (n == 0) {
            /* Hot while a lockstep runner is attached: its bench, this hub and the DUT
             * hand work to each other every few microseconds, and waking a sleeping
             * vCPU costs ~40 us here (most of a lockstep tick). Spin, yielding the core
             * to anyone runnable, until HOT_SPIN_NS pass without an event -- unless the
             * machine is contended: a core nobody else wants is the only one worth it. */
            uint64_t before = now_ns(CLOCK_MONOTONIC);
            if (before - last_event_ns < HOT_SPIN_NS && before >= cold_until_ns) {
                sched_yield();
                uint64_t after = now_ns(CLOCK_MONOTONIC);
                if (after - before < CONTENDED_YIELD_NS)
                    continue;
                cold_until_ns = after + CONTENDED_COLD_NS;
            }
            n = epoll_wait(epfd, events, 64, -1);
        }
        last_event_ns = now_ns(CLOCK_MONOTONIC);
        if (n < 0) {
            if (errno == EINTR)
                continue;
            die("epoll_wait");
        }
        dispatch(events, n);
    }
    unlink(sock_path);
    unlink(pid_path);
    return 0;
}
#endif /* !HV_INPROC */

#ifdef HV_INPROC
/*
 * libhilvcanhub.so: the hub inside a lockstep runner's process. It has no thread of its
 * own: the runner turns it (hv_inproc_pump) wherever it waits for the hub -- after each
 * frame it sends, in each settle, while it waits for a reply -- so no process of its own
 * spins a core to answer within microseconds, and a settle asks no other process.
 * One per process (the hub's state is this file's).
 */
#include <pthread.h>

#define HV_EXPORT __attribute__((visibility("default")))

/* The last pump found nothing left to read (every SIOCINQ is 0). */
static bool pumped_idle;

/* ctypes lets go of the GIL during a call, so two threads of the runner (a bind waiting
 * for its reply, a send) may be in here at once: one at a time through the hub's state. */
static pthread_mutex_t hub_lock = PTHREAD_MUTEX_INITIALIZER;

/* Open a hub in `dir` (made if missing) with `bitrate`. 0, or an errno value with `err`
 * saying what failed. */
static int open_locked(const char *dir, uint32_t bitrate, char *err, size_t errlen)
{
    if (epfd >= 0) {
        snprintf(err, errlen, "a hub already runs in this process");
        return EBUSY;
    }
    if (mkdir(dir, 0700) < 0 && errno != EEXIST) {
        snprintf(err, errlen, "%s", dir);
        return errno;
    }
    default_bitrate = bitrate ? bitrate : HV_DEFAULT_BITRATE;
    const char *why;
    listen_fd = open_listener(dir, &why);
    if (listen_fd < 0) {
        int e = errno;
        snprintf(err, errlen, "%s", why);
        return e;
    }
    epfd = epoll_create1(EPOLL_CLOEXEC);
    if (epfd < 0) {
        int e = errno;
        snprintf(err, errlen, "epoll_create1");
        close(listen_fd);
        listen_fd = -1;
        unlink(sock_path);
        unlink(pid_path);
        release_lock();
        return e;
    }
    struct epoll_event ev = { .events = EPOLLIN, .data.u64 = (uint64_t)listen_fd };
    epoll_ctl(epfd, EPOLL_CTL_ADD, listen_fd, &ev);
    running = true;
    return 0;
}

HV_EXPORT int hv_inproc_open(const char *dir, uint32_t bitrate, char *err, size_t errlen)
{
    pthread_mutex_lock(&hub_lock);
    int e = open_locked(dir, bitrate, err, errlen);
    pthread_mutex_unlock(&hub_lock);
    return e;
}

/* Readable when the hub has something to do (an epoll descriptor): wait on it, then pump. */
HV_EXPORT int hv_inproc_fd(void)
{
    return epfd;
}

/* Route everything readable now, pass after pass, until nothing is left (or
 * HV_SETTLE_PASSES passes: a client that never stops sending). Returns the events taken. */
static int pump_locked(void)
{
    struct epoll_event events[64];
    int taken = 0;
    pumped_idle = false;
    for (int pass = 0; pass < HV_SETTLE_PASSES; pass++) {
        int n = epoll_wait(epfd, events, 64, 0);
        if (n < 0) {
            if (errno == EINTR)
                continue;
            return -errno;
        }
        if (n == 0) {
            pumped_idle = true;
            break;
        }
        dispatch(events, n);
        taken += n;
    }
    if (settles_pending) /* a runner in another process asking this one's hub */
        answer_settles(pumped_idle);
    return taken;
}

HV_EXPORT int hv_inproc_pump(void)
{
    pthread_mutex_lock(&hub_lock);
    int taken = pump_locked();
    pthread_mutex_unlock(&hub_lock);
    return taken;
}

/* The client bound with `token`, alive and a CAN_RAW one; NULL if none. */
static struct client *can_client_by_token(uint64_t token)
{
    for (size_t i = 0; i < n_can; i++) {
        struct client *c = can_clients[i];
        if (c->token == token && !c->dead && c->kind == CLIENT_CAN)
            return c;
    }
    return NULL;
}

/* Route one datagram `buf` (a frame, or a send-to header and a frame) as if the CAN_RAW
 * client bound with `token` had just sent it and the hub had read it: the bench's own
 * sends skip their socket (a send, an epoll_wait and a recv fewer a frame). 0, or -ENOTCONN
 * when no live client has that token. */
HV_EXPORT int32_t hv_inproc_send(uint64_t token, const void *buf, size_t len)
{
    int32_t err = -ENOTCONN;
    pthread_mutex_lock(&hub_lock);
    struct client *c = can_client_by_token(token);
    if (c) {
        handle_frame(c, buf, len);
        if (reap_needed) /* a receiver that failed while routing */
            reap_dead();
        err = 0;
    }
    pthread_mutex_unlock(&hub_lock);
    return err;
}

/* From now on, frames routed to the client bound with `token` are kept for
 * hv_inproc_take rather than sent to its socket (what its socket already holds stays
 * there, older than anything kept). 0, -ENOTCONN, or -ENOMEM. */
HV_EXPORT int32_t hv_inproc_keep(uint64_t token)
{
    int32_t err = 0;
    pthread_mutex_lock(&hub_lock);
    struct client *c = can_client_by_token(token);
    if (!c)
        err = -ENOTCONN;
    else if (!c->local && !(c->local = calloc(1, sizeof(*c->local))))
        err = -ENOMEM;
    pthread_mutex_unlock(&hub_lock);
    return err;
}

/* Move whole datagrams kept for `token` into `out` (each a uint32_t length, then the
 * datagram), oldest first, as many as fit in `cap` bytes. The bytes written (0: none
 * kept), or -ENOTCONN when the client is gone (the hub closed, or it was never kept). */
HV_EXPORT int32_t hv_inproc_take(uint64_t token, unsigned char *out, size_t cap)
{
    int32_t got = -ENOTCONN;
    pthread_mutex_lock(&hub_lock);
    struct client *c = can_client_by_token(token);
    if (c && c->local) {
        struct local_queue *q = c->local;
        size_t n = 0;
        while (q->head + n < q->len) {
            uint32_t len;
            memcpy(&len, q->buf + q->head + n, sizeof(len));
            if (n + sizeof(len) + len > cap)
                break;
            n += sizeof(len) + len;
            q->count--;
            kept_total--;
        }
        if (n)
            memcpy(out, q->buf + q->head, n);
        q->head += n;
        got = (int32_t)n;
    }
    pthread_mutex_unlock(&hub_lock);
    return got;
}

/* Datagrams kept for all of this process's buses together, not taken yet: 0 lets a
 * settle skip asking each bus. */
HV_EXPORT uint32_t hv_inproc_kept(void)
{
    pthread_mutex_lock(&hub_lock);
    uint32_t n = kept_total;
    pthread_mutex_unlock(&hub_lock);
    return n;
}

/* As HV_OP_QUIET_SETTLED for this process: pump, then the connections with a frame in
 * flight, not counting frames queued to this process's own sockets (it drains them). */
HV_EXPORT int32_t hv_inproc_settled_busy(void)
{
    pthread_mutex_lock(&hub_lock);
    int32_t busy = pump_locked();
    if (busy >= 0)
        busy = busy_connections(NULL, getpid(), pumped_idle);
    pthread_mutex_unlock(&hub_lock);
    return busy;
}

/* Close every connection and the listener, remove the socket, release the lock; the
 * process may open a hub again afterwards. */
static void close_locked(void)
{
    if (epfd < 0)
        return;
    for (size_t i = 0; i < by_fd_len; i++)
        if (by_fd[i])
            client_close(by_fd[i]);
    free(by_fd);
    by_fd = NULL;
    by_fd_len = 0;
    free(can_clients);
    can_clients = NULL;
    n_can = cap_can = 0;
    memset(ifaces, 0, sizeof(ifaces));
    next_ifindex = HV_IFINDEX_BASE;
    quiet_askers = settles_pending = 0;
    reap_needed = false;
    unlink(sock_path);
    unlink(pid_path);
    close(listen_fd);
    close(epfd);
    release_lock();
    listen_fd = epfd = -1;
}

HV_EXPORT void hv_inproc_close(void)
{
    pthread_mutex_lock(&hub_lock);
    close_locked();
    pthread_mutex_unlock(&hub_lock);
}
#endif /* HV_INPROC */
