/*
 * libhilvcan.so: LD_PRELOAD library that gives an unmodified, dynamically
 * linked program the SocketCAN CAN_RAW API on top of the hilvcan hub.
 *
 * socket(PF_CAN, SOCK_RAW, CAN_RAW) returns a real AF_UNIX SOCK_SEQPACKET
 * socket that bind() connects to the hub, so poll/select/epoll and fcntl
 * work on it untouched. The calls that carry CAN semantics are wrapped, and
 * only for those fds: bind, CAN_RAW socket options, the interface ioctls,
 * and the data calls, which add what the kernel would (frame size checks,
 * the receive address, MSG_CONFIRM/MSG_DONTROUTE, SIOCGSTAMP). Everything
 * else goes straight to libc via dlsym(RTLD_NEXT).
 */
#define _GNU_SOURCE
#include <dirent.h>
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <linux/can.h>
#include <linux/can/bcm.h>
#include <linux/can/raw.h>
#include <linux/sockios.h>
#include <net/if.h>
#include <poll.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <sys/uio.h>
#include <sys/un.h>
#include <time.h>
#include <unistd.h>

#include "hilvcan_proto.h"

#define EXPORT          __attribute__((visibility("default")))
#define MAX_FDS         65536
#define HUB_TIMEOUT_MS  3000
#define CLIENT_SNDBUF   (4 << 20)
#define RAW_MIN_NAMELEN 8 /* what the kernel fills in for a CAN_RAW address */

#ifndef SIOCGSTAMP_OLD
#define SIOCGSTAMP_OLD   0x8906
#define SIOCGSTAMPNS_OLD 0x8907
#endif
#define HV_SIOCGSTAMP_NEW   _IOR(0x89, 0x06, long long[2])
#define HV_SIOCGSTAMPNS_NEW _IOR(0x89, 0x07, long long[2])

struct vsock {
    int refs;       /* fds sharing this socket (dup) */
    bool connected; /* has a hub connection (bound, or unbound but has sent) */
    bool bound;
    int32_t ifindex;
    uint32_t mtu;
    uint64_t token;
    uint32_t flags;
    uint32_t err_mask;
    uint32_t nfilters;
    struct can_filter *filters;
    uint64_t last_ts_ns;
    bool rxq_ovfl; /* SO_RXQ_OVFL: report the hub's drop count as the kernel does */
    bool bcm;      /* a CAN_BCM socket: connect() binds it, writes are BCM messages */
};

static struct vsock **table;
static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;

/* ---- libc ---- */

/* dlsym returns an object pointer; copying it avoids ISO C's ban on
 * converting one to a function pointer. */
#define REAL(ret, name, args)                                                                      \
    static ret(*real_##name) args;                                                                 \
    static ret(*get_##name(void)) args                                                             \
    {                                                                                              \
        ret(*fp) args = __atomic_load_n(&real_##name, __ATOMIC_ACQUIRE);                           \
        if (!fp) {                                                                                 \
            void *sym = dlsym(RTLD_NEXT, #name);                                                   \
            memcpy(&fp, &sym, sizeof(fp));                                                         \
            __atomic_store_n(&real_##name, fp, __ATOMIC_RELEASE);                                  \
        }                                                                                          \
        return fp;                                                                                 \
    }

REAL(int, socket, (int, int, int))
REAL(int, close, (int))
REAL(int, bind, (int, const struct sockaddr *, socklen_t))
REAL(int, connect, (int, const struct sockaddr *, socklen_t))
REAL(int, dup, (int))
REAL(int, dup2, (int, int))
REAL(int, dup3, (int, int, int))
REAL(int, fcntl, (int, int, ...))
REAL(int, ioctl, (int, unsigned long, ...))
REAL(int, setsockopt, (int, int, int, const void *, socklen_t))
REAL(int, getsockopt, (int, int, int, void *, socklen_t *))
REAL(int, getsockname, (int, struct sockaddr *, socklen_t *))
REAL(int, getpeername, (int, struct sockaddr *, socklen_t *))
REAL(ssize_t, read, (int, void *, size_t))
REAL(ssize_t, readv, (int, const struct iovec *, int))
REAL(ssize_t, recv, (int, void *, size_t, int))
REAL(ssize_t, recvfrom, (int, void *, size_t, int, struct sockaddr *, socklen_t *))
REAL(ssize_t, recvmsg, (int, struct msghdr *, int))
REAL(ssize_t, write, (int, const void *, size_t))
REAL(ssize_t, writev, (int, const struct iovec *, int))
REAL(ssize_t, send, (int, const void *, size_t, int))
REAL(ssize_t, sendto, (int, const void *, size_t, int, const struct sockaddr *, socklen_t))
REAL(ssize_t, sendmsg, (int, const struct msghdr *, int))
REAL(int, poll, (struct pollfd *, nfds_t, int))
REAL(int, recvmmsg, (int, struct mmsghdr *, unsigned int, int, struct timespec *))
REAL(int, sendmmsg, (int, struct mmsghdr *, unsigned int, int))
REAL(unsigned int, if_nametoindex, (const char *))
REAL(char *, if_indextoname, (unsigned int, char *))
REAL(struct if_nameindex *, if_nameindex, (void))
REAL(void, if_freenameindex, (struct if_nameindex *))

/* glibc declares the sockaddr arguments as a transparent union under
 * _GNU_SOURCE; these read the plain pointer out of it either way. */
#if defined(__USE_GNU) && !defined(__cplusplus)
#define SA(u)       ((u).__sockaddr__)
#define SA_CONST(u) ((u).__sockaddr__)
#else
#define SA(u)       (u)
#define SA_CONST(u) (u)
#endif

/* ---- fd table ---- */

static inline struct vsock *lookup(int fd)
{
    struct vsock **t = __atomic_load_n(&table, __ATOMIC_ACQUIRE);
    if (!t || fd < 0 || fd >= MAX_FDS)
        return NULL;
    return __atomic_load_n(&t[fd], __ATOMIC_ACQUIRE);
}

/* Caller holds `lock`. */
static int table_set(int fd, struct vsock *vs)
{
    if (fd < 0 || fd >= MAX_FDS)
        return EMFILE;
    if (!table) {
        struct vsock **t = calloc(MAX_FDS, sizeof(*t));
        if (!t)
            return ENOMEM;
        __atomic_store_n(&table, t, __ATOMIC_RELEASE);
    }
    __atomic_store_n(&table[fd], vs, __ATOMIC_RELEASE);
    return 0;
}

static void vsock_unref(struct vsock *vs)
{
    if (--vs->refs == 0) {
        free(vs->filters);
        free(vs);
    }
}

/* Forget fd (closed or overwritten). Caller holds `lock`. */
static void table_clear(int fd)
{
    struct vsock *vs = lookup(fd);
    if (!vs)
        return;
    __atomic_store_n(&table[fd], NULL, __ATOMIC_RELEASE);
    vsock_unref(vs);
}

static void table_dup(int oldfd, int newfd)
{
    pthread_mutex_lock(&lock);
    struct vsock *vs = lookup(oldfd);
    table_clear(newfd);
    if (vs && table_set(newfd, vs) == 0)
        vs->refs++;
    pthread_mutex_unlock(&lock);
}

/* ---- hub connection ---- */

static int hub_addr(struct sockaddr_un *sa)
{
    const char *dir = getenv("HILVCAN_DIR");
    char def[64];
    if (!dir || !*dir) {
        snprintf(def, sizeof(def), "/tmp/hilvcan-%u/default", (unsigned)getuid());
        dir = def;
    }
    memset(sa, 0, sizeof(*sa));
    sa->sun_family = AF_UNIX;
    int n = snprintf(sa->sun_path, sizeof(sa->sun_path), "%s/%s", dir, HV_SOCK_NAME);
    return (n < 0 || (size_t)n >= sizeof(sa->sun_path)) ? ENAMETOOLONG : 0;
}

/* Connect `fd` (an AF_UNIX SOCK_SEQPACKET socket) to the hub. */
static int hub_connect(int fd)
{
    struct sockaddr_un sa;
    int err = hub_addr(&sa);
    if (err)
        return err;
    if (get_connect()(fd, (struct sockaddr *)&sa, sizeof(sa)) < 0)
        return errno;
    return 0;
}

/* Wait for and read one packet; a hub that neither answers nor dies within
 * HUB_TIMEOUT_MS counts as gone, so callers never hang on it. */
static ssize_t hub_recv(int fd, void *buf, size_t cap)
{
    struct pollfd p = { .fd = fd, .events = POLLIN };
    for (;;) {
        /* libc's poll, not the global one: under libhiltime.so (lockstep) a talk with
         * the hub is work, not a wait of the program's, so virtual time must not move
         * while it lasts (the hub cannot report a connection it has not accepted). */
        int r = get_poll()(&p, 1, HUB_TIMEOUT_MS);
        if (r < 0 && errno == EINTR)
            continue;
        if (r <= 0) {
            errno = ETIMEDOUT;
            return -1;
        }
        ssize_t n = get_recv()(fd, buf, cap, MSG_DONTWAIT);
        if (n < 0 && (errno == EINTR || errno == EAGAIN))
            continue;
        return n;
    }
}

/* One-shot request on a fresh connection; returns the reply length or -1. */
static ssize_t hub_request(const void *req, size_t len, void *reply, size_t cap)
{
    int fd = get_socket()(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0);
    if (fd < 0)
        return -1;
    ssize_t n = -1;
    int err = hub_connect(fd);
    if (err == 0 && get_send()(fd, req, len, MSG_NOSIGNAL) == (ssize_t)len)
        n = hub_recv(fd, reply, cap);
    int saved = err ? err : errno;
    get_close()(fd);
    errno = saved;
    return n;
}

struct iface_list {
    struct hv_reply hdr;
    struct hv_iface_info info[HV_MAX_IFACES];
};

/* Current interfaces (0 when there is no hub). */
static int hub_list(struct iface_list *out)
{
    struct hv_hdr req = { HV_MAGIC, HV_OP_LIST };
    ssize_t n = hub_request(&req, sizeof(req), out, sizeof(*out));
    if (n < (ssize_t)sizeof(out->hdr) || out->hdr.hdr.op != HV_OP_REPLY)
        return 0;
    int count = out->hdr.ifindex;
    if (count < 0 || (size_t)n < sizeof(out->hdr) + (size_t)count * sizeof(out->info[0]))
        return 0;
    return count;
}

/* Heap, not stack or TLS: every thread of every preloaded program would pay for it. */
static bool find_iface(const char *name, int32_t ifindex, struct hv_iface_info *found)
{
    struct iface_list *list = malloc(sizeof(*list));
    if (!list)
        return false;
    int n = hub_list(list);
    bool hit = false;
    for (int i = 0; i < n && !hit; i++) {
        const struct hv_iface_info *it = &list->info[i];
        if ((name && strncmp(it->name, name, IFNAMSIZ) == 0) || (!name && it->ifindex == ifindex)) {
            *found = *it;
            hit = true;
        }
    }
    free(list);
    return hit;
}

static void fill_opts(const struct vsock *vs, struct hv_sockopts *o)
{
    o->flags = vs->flags;
    o->err_mask = vs->err_mask;
    o->nfilters = vs->nfilters;
    o->pad = 0;
}

/* Tell the hub about changed options and wait until it applies them, so
 * frames sent after setsockopt() returns see the new filters. */
static void push_opts(const struct vsock *vs)
{
    size_t flen = vs->nfilters * sizeof(struct can_filter);
    size_t len = sizeof(struct hv_setopt_req) + flen;
    struct hv_setopt_req *req = malloc(len);
    if (!req)
        return;
    req->hdr.magic = HV_MAGIC;
    req->hdr.op = HV_OP_SETOPT;
    req->token = vs->token;
    fill_opts(vs, &req->opts);
    if (flen)
        memcpy(req + 1, vs->filters, flen);
    struct hv_reply rep;
    int saved = errno;
    /* A hub that is gone has no filters to update; setsockopt still succeeds. */
    hub_request(req, len, &rep, sizeof(rep));
    errno = saved;
    free(req);
}

/* The kernel hands a frame to vcan at once; here it waits in this socket
 * until the hub reads it, and poll() reports POLLOUT only while under a
 * quarter of the send buffer is used. A large buffer keeps bursts from
 * looking like a full transmit queue. */
static void grow_sndbuf(int fd)
{
    int sndbuf = CLIENT_SNDBUF;
    if (get_setsockopt()(fd, SOL_SOCKET, SO_SNDBUFFORCE, &sndbuf, sizeof(sndbuf)) < 0)
        get_setsockopt()(fd, SOL_SOCKET, SO_SNDBUF, &sndbuf, sizeof(sndbuf));
}

/* Swap the socket under `fd` for a fresh, unconnected one with the same
 * file flags and timestamp options (an AF_UNIX socket cannot be
 * disconnected, and a failed or repeated bind needs a new connection). */
static int replace_socket(int fd)
{
    static const int copied[] = { SO_TIMESTAMP, SO_TIMESTAMPNS, SO_RXQ_OVFL };
    int fl = get_fcntl()(fd, F_GETFL);
    int fdfl = get_fcntl()(fd, F_GETFD);
    int nfd = get_socket()(AF_UNIX, SOCK_SEQPACKET, 0);
    if (nfd < 0)
        return errno;
    for (size_t i = 0; i < sizeof(copied) / sizeof(copied[0]); i++) {
        int v = 0;
        socklen_t l = sizeof(v);
        if (get_getsockopt()(fd, SOL_SOCKET, copied[i], &v, &l) == 0 && v)
            get_setsockopt()(nfd, SOL_SOCKET, copied[i], &v, sizeof(v));
    }
    static const int timeouts[] = { SO_RCVTIMEO, SO_SNDTIMEO };
    for (size_t i = 0; i < sizeof(timeouts) / sizeof(timeouts[0]); i++) {
        struct timeval tv;
        socklen_t l = sizeof(tv);
        if (get_getsockopt()(fd, SOL_SOCKET, timeouts[i], &tv, &l) == 0 &&
            (tv.tv_sec || tv.tv_usec))
            get_setsockopt()(nfd, SOL_SOCKET, timeouts[i], &tv, sizeof(tv));
    }
    grow_sndbuf(nfd);
    if (fl >= 0)
        get_fcntl()(nfd, F_SETFL, fl & O_NONBLOCK);
    int r = get_dup3()(nfd, fd, (fdfl >= 0 && (fdfl & FD_CLOEXEC)) ? O_CLOEXEC : 0);
    int err = r < 0 ? errno : 0;
    get_close()(nfd);
    return err;
}

/* Connect the unconnected `fd` to the hub as a CAN socket on `ifindex`
 * (HV_IFINDEX_TXONLY: an unbound socket, which only sends with sendto()). */
static int hub_attach(struct vsock *vs, int fd, int32_t ifindex)
{
    int err = hub_connect(fd);
    if (err) /* no hub means no interfaces */
        return (err == ENOENT || err == ECONNREFUSED) ? ENODEV : err;
    size_t flen = vs->nfilters * sizeof(struct can_filter);
    size_t rlen = sizeof(struct hv_bind_req) + flen;
    struct hv_bind_req *req = calloc(1, rlen);
    if (!req) {
        replace_socket(fd);
        return ENOMEM;
    }
    req->hdr.magic = HV_MAGIC;
    req->hdr.op = HV_OP_BIND;
    req->ifindex = ifindex;
    struct stat st;
    if (fstat(fd, &st) == 0)
        req->inode = (uint64_t)st.st_ino;
    fill_opts(vs, &req->opts);
    if (flen)
        memcpy(req + 1, vs->filters, flen);
    struct hv_reply rep;
    ssize_t n = -1;
    if (get_send()(fd, req, rlen, MSG_NOSIGNAL) == (ssize_t)rlen)
        n = hub_recv(fd, &rep, sizeof(rep));
    free(req);
    if (n != (ssize_t)sizeof(rep) || rep.hdr.op != HV_OP_REPLY || !rep.token) {
        /* The hub closed the connection (or never answered): start afresh. */
        err = (n == (ssize_t)sizeof(rep) && rep.err) ? rep.err : ENODEV;
        replace_socket(fd);
        return err;
    }
    /* Even a refused bind leaves a connected, unbound socket behind. */
    vs->connected = true;
    vs->token = rep.token;
    if (rep.err)
        return rep.err;
    vs->bound = ifindex != HV_IFINDEX_TXONLY;
    vs->ifindex = vs->bound ? rep.ifindex : 0;
    vs->mtu = rep.mtu;
    return 0;
}

/* bind() on a socket the hub already knows: the same connection moves, so
 * frames already queued stay readable, as after a kernel rebind. */
static int hub_rebind(struct vsock *vs, int32_t ifindex)
{
    size_t flen = vs->nfilters * sizeof(struct can_filter);
    size_t rlen = sizeof(struct hv_rebind_req) + flen;
    struct hv_rebind_req *req = calloc(1, rlen);
    if (!req)
        return ENOMEM;
    req->hdr.magic = HV_MAGIC;
    req->hdr.op = HV_OP_REBIND;
    req->token = vs->token;
    req->ifindex = ifindex;
    fill_opts(vs, &req->opts);
    if (flen)
        memcpy(req + 1, vs->filters, flen);
    struct hv_reply rep;
    ssize_t n = hub_request(req, rlen, &rep, sizeof(rep));
    free(req);
    if (n != (ssize_t)sizeof(rep) || rep.hdr.op != HV_OP_REPLY)
        return ENODEV; /* no hub, no interfaces */
    if (rep.err)
        return rep.err;
    vs->bound = true;
    vs->ifindex = rep.ifindex;
    vs->mtu = rep.mtu;
    return 0;
}

static int vs_bind(struct vsock *vs, int fd, const struct sockaddr *addr, socklen_t len)
{
    const struct sockaddr_can *ca = (const struct sockaddr_can *)addr;
    if (!addr || len < RAW_MIN_NAMELEN || ca->can_family != AF_CAN)
        return EINVAL;
    if (ca->can_ifindex < 0)
        return ENODEV;
    if (vs->connected) {
        int err = hub_rebind(vs, ca->can_ifindex);
        if (err != HV_ERR_UNKNOWN_TOKEN)
            return err;
        /* The hub restarted and forgot this socket: reconnect. */
        err = replace_socket(fd);
        if (err)
            return err;
        vs->connected = false;
        vs->bound = false;
    }
    return hub_attach(vs, fd, ca->can_ifindex);
}

/* ---- sockets inherited across execve ---- */

/* Rebuild the state of an inherited CAN socket from the hub (which knows it
 * by its inode); returns NULL if the hub does not. */
static struct vsock *describe(uint64_t inode)
{
    struct hv_describe_req req = { { HV_MAGIC, HV_OP_DESCRIBE }, inode };
    static char buf[sizeof(struct hv_reply) + sizeof(struct hv_sockopts) +
                    HV_MAX_FILTERS * sizeof(struct can_filter)];
    ssize_t n = hub_request(&req, sizeof(req), buf, sizeof(buf));
    struct hv_reply rep;
    struct hv_sockopts o;
    if (n < (ssize_t)(sizeof(rep) + sizeof(o)))
        return NULL;
    memcpy(&rep, buf, sizeof(rep));
    memcpy(&o, buf + sizeof(rep), sizeof(o));
    size_t flen = (size_t)o.nfilters * sizeof(struct can_filter);
    if (rep.err || o.nfilters > HV_MAX_FILTERS || (size_t)n < sizeof(rep) + sizeof(o) + flen)
        return NULL;
    struct vsock *vs = calloc(1, sizeof(*vs));
    if (!vs || (flen && !(vs->filters = malloc(flen)))) {
        free(vs);
        return NULL;
    }
    if (flen)
        memcpy(vs->filters, buf + sizeof(rep) + sizeof(o), flen);
    vs->refs = 0;
    vs->connected = true;
    vs->bound = rep.ifindex != HV_IFINDEX_TXONLY;
    vs->ifindex = vs->bound ? rep.ifindex : 0;
    vs->mtu = rep.mtu;
    vs->token = rep.token;
    vs->flags = o.flags;
    vs->err_mask = o.err_mask;
    vs->nfilters = o.nfilters;
    return vs;
}

/* A CAN socket is an AF_UNIX connection to the hub, and survives execve();
 * the table describing it does not. Find such fds in a fresh image and
 * describe them again, so the program exec'd with one keeps a CAN socket. */
__attribute__((constructor)) static void adopt_inherited(void)
{
    struct sockaddr_un hub;
    if (hub_addr(&hub))
        return;
    DIR *d = opendir("/proc/self/fd");
    if (!d)
        return;
    struct {
        uint64_t inode;
        struct vsock *vs;
    } seen[16];
    size_t nseen = 0;
    int saved = errno;
    for (struct dirent *e; (e = readdir(d));) {
        char *end;
        long fd = strtol(e->d_name, &end, 10);
        struct stat st;
        int v = 0;
        socklen_t l = sizeof(v);
        if (*end || e->d_name[0] == 0 || fd < 0 || fd >= MAX_FDS || fd == dirfd(d))
            continue;
        if (fstat((int)fd, &st) < 0 || !S_ISSOCK(st.st_mode))
            continue;
        if (get_getsockopt()((int)fd, SOL_SOCKET, SO_TYPE, &v, &l) < 0 || v != SOCK_SEQPACKET)
            continue;
        struct sockaddr_un peer;
        socklen_t pl = sizeof(peer);
        memset(&peer, 0, sizeof(peer));
        if (get_getpeername()((int)fd, (struct sockaddr *)&peer, &pl) < 0 ||
            peer.sun_family != AF_UNIX ||
            strncmp(peer.sun_path, hub.sun_path, sizeof(peer.sun_path)) != 0)
            continue;
        struct vsock *vs = NULL;
        for (size_t i = 0; i < nseen && !vs; i++)
            if (seen[i].inode == (uint64_t)st.st_ino)
                vs = seen[i].vs; /* a dup of one already adopted */
        if (!vs) {
            vs = describe((uint64_t)st.st_ino);
            if (!vs)
                continue;
            if (nseen < sizeof(seen) / sizeof(seen[0]))
                seen[nseen++] = (typeof(seen[0])){ (uint64_t)st.st_ino, vs };
            int on = 0;
            l = sizeof(on);
            vs->rxq_ovfl = get_getsockopt()((int)fd, SOL_SOCKET, SO_RXQ_OVFL, &on, &l) == 0 && on;
        }
        pthread_mutex_lock(&lock);
        if (table_set((int)fd, vs) == 0)
            vs->refs++;
        pthread_mutex_unlock(&lock);
    }
    closedir(d);
    errno = saved;
}

/* ---- socket lifecycle ---- */

EXPORT int socket(int domain, int type, int protocol)
{
    if (domain != PF_CAN)
        return get_socket()(domain, type, protocol);
    int saved_errno = errno;
    int base = type & ~(SOCK_NONBLOCK | SOCK_CLOEXEC);
    bool bcm = base == SOCK_DGRAM && protocol == CAN_BCM;
    if (!bcm && (base != SOCK_RAW || protocol != CAN_RAW)) {
        /* ISO-TP and J1939 are not emulated. */
        errno = EPROTONOSUPPORT;
        return -1;
    }
    struct vsock *vs = calloc(1, sizeof(*vs));
    if (!vs) {
        errno = ENOMEM;
        return -1;
    }
    /* Kernel defaults: loopback on, one filter that passes everything. */
    vs->refs = 1;
    vs->bcm = bcm;
    vs->flags = HV_OPT_LOOPBACK;
    vs->nfilters = 1;
    vs->filters = calloc(1, sizeof(struct can_filter));
    int fd = get_socket()(AF_UNIX, SOCK_SEQPACKET | (type & (SOCK_NONBLOCK | SOCK_CLOEXEC)), 0);
    if (fd < 0 || !vs->filters) {
        int saved = fd < 0 ? errno : ENOMEM;
        free(vs->filters);
        free(vs);
        if (fd >= 0)
            get_close()(fd);
        errno = saved;
        return -1;
    }
    grow_sndbuf(fd);
    pthread_mutex_lock(&lock);
    table_clear(fd);
    int err = table_set(fd, vs);
    /* Join the hub at once where there is one, so an unbound socket polls as
     * writable, as the kernel's does; without a hub bind() connects later. */
    if (!err && !bcm)
        hub_attach(vs, fd, HV_IFINDEX_TXONLY);
    pthread_mutex_unlock(&lock);
    if (err) {
        get_close()(fd);
        free(vs->filters);
        free(vs);
        errno = err;
        return -1;
    }
    errno = saved_errno;
    return fd;
}

EXPORT int close(int fd)
{
    if (lookup(fd)) {
        pthread_mutex_lock(&lock);
        table_clear(fd);
        pthread_mutex_unlock(&lock);
    }
    return get_close()(fd);
}

EXPORT int dup(int fd)
{
    int n = get_dup()(fd);
    if (n >= 0 && lookup(fd))
        table_dup(fd, n);
    return n;
}

EXPORT int dup2(int fd, int fd2)
{
    int n = get_dup2()(fd, fd2);
    if (n >= 0 && fd != fd2 && (lookup(fd) || lookup(fd2)))
        table_dup(fd, n);
    return n;
}

EXPORT int dup3(int fd, int fd2, int flags)
{
    int n = get_dup3()(fd, fd2, flags);
    if (n >= 0 && (lookup(fd) || lookup(fd2)))
        table_dup(fd, n);
    return n;
}

static int fcntl_common(int fd, int cmd, va_list ap)
{
    void *arg = va_arg(ap, void *);
    int r = get_fcntl()(fd, cmd, arg);
    if (r >= 0 && (cmd == F_DUPFD || cmd == F_DUPFD_CLOEXEC) && lookup(fd))
        table_dup(fd, r);
    return r;
}

EXPORT int fcntl(int fd, int cmd, ...)
{
    va_list ap;
    va_start(ap, cmd);
    int r = fcntl_common(fd, cmd, ap);
    va_end(ap);
    return r;
}

EXPORT int fcntl64(int fd, int cmd, ...)
{
    va_list ap;
    va_start(ap, cmd);
    int r = fcntl_common(fd, cmd, ap);
    va_end(ap);
    return r;
}

EXPORT int bind(int fd, __CONST_SOCKADDR_ARG uaddr, socklen_t len)
{
    const struct sockaddr *addr = SA_CONST(uaddr);
    struct vsock *vs = lookup(fd);
    if (!vs)
        return get_bind()(fd, addr, len);
    if (vs->bcm) {
        errno = EOPNOTSUPP; /* CAN_BCM sockets are bound with connect() */
        return -1;
    }
    pthread_mutex_lock(&lock);
    int err = vs_bind(vs, fd, addr, len);
    pthread_mutex_unlock(&lock);
    if (err) {
        errno = err;
        return -1;
    }
    return 0;
}

/* connect() binds a CAN_BCM socket to its interface. */
static int bcm_connect(struct vsock *vs, int fd, const struct sockaddr *addr, socklen_t len)
{
    const struct sockaddr_can *ca = (const struct sockaddr_can *)addr;
    if (!addr || len < RAW_MIN_NAMELEN || ca->can_family != AF_CAN)
        return EINVAL;
    if (vs->connected)
        return EISCONN;
    if (ca->can_ifindex <= 0)
        return ENODEV; /* an "any" BCM socket would need an address per message */
    int err = hub_connect(fd);
    if (err)
        return (err == ENOENT || err == ECONNREFUSED) ? ENODEV : err;
    struct hv_bind_req req;
    memset(&req, 0, sizeof(req));
    req.hdr.magic = HV_MAGIC;
    req.hdr.op = HV_OP_BCM_BIND;
    req.ifindex = ca->can_ifindex;
    struct hv_reply rep;
    ssize_t n = -1;
    if (get_send()(fd, &req, sizeof(req), MSG_NOSIGNAL) == (ssize_t)sizeof(req))
        n = hub_recv(fd, &rep, sizeof(rep));
    if (n != (ssize_t)sizeof(rep) || rep.hdr.op != HV_OP_REPLY || rep.err) {
        err = (n == (ssize_t)sizeof(rep) && rep.err) ? rep.err : ENODEV;
        replace_socket(fd);
        return err;
    }
    vs->connected = true;
    vs->bound = true;
    vs->ifindex = rep.ifindex;
    vs->mtu = rep.mtu;
    vs->token = rep.token;
    return 0;
}

EXPORT int connect(int fd, __CONST_SOCKADDR_ARG uaddr, socklen_t len)
{
    const struct sockaddr *addr = SA_CONST(uaddr);
    struct vsock *vs = lookup(fd);
    if (vs && vs->bcm) {
        pthread_mutex_lock(&lock);
        int err = bcm_connect(vs, fd, addr, len);
        pthread_mutex_unlock(&lock);
        if (err) {
            errno = err;
            return -1;
        }
        return 0;
    }
    if (vs) {
        errno = EOPNOTSUPP; /* CAN_RAW has no connect */
        return -1;
    }
    return get_connect()(fd, addr, len);
}

EXPORT int getsockname(int fd, __SOCKADDR_ARG uaddr, socklen_t *len)
{
    struct sockaddr *addr = SA(uaddr);
    struct vsock *vs = lookup(fd);
    if (!vs)
        return get_getsockname()(fd, addr, len);
    struct sockaddr_can ca = { .can_family = AF_CAN, .can_ifindex = vs->bound ? vs->ifindex : 0 };
    if (!len) {
        errno = EFAULT;
        return -1;
    }
    memcpy(addr, &ca, *len < RAW_MIN_NAMELEN ? *len : RAW_MIN_NAMELEN);
    *len = RAW_MIN_NAMELEN;
    return 0;
}

EXPORT int getpeername(int fd, __SOCKADDR_ARG uaddr, socklen_t *len)
{
    struct sockaddr *addr = SA(uaddr);
    if (lookup(fd)) {
        errno = EOPNOTSUPP;
        return -1;
    }
    return get_getpeername()(fd, addr, len);
}

/* ---- options ---- */

static int int_opt(const void *val, socklen_t len, int *out)
{
    if (len != sizeof(int) || !val)
        return EINVAL;
    memcpy(out, val, sizeof(int));
    return 0;
}

static void set_flag(struct vsock *vs, uint32_t flag, int on)
{
    vs->flags = on ? (vs->flags | flag) : (vs->flags & ~flag);
}

static int vs_setsockopt(struct vsock *vs, int name, const void *val, socklen_t len)
{
    int on = 0, err = 0;
    switch (name) {
    case CAN_RAW_FILTER: {
        if (len % sizeof(struct can_filter) != 0 ||
            len > CAN_RAW_FILTER_MAX * sizeof(struct can_filter) || (len && !val))
            return EINVAL;
        uint32_t count = len / sizeof(struct can_filter);
        struct can_filter *f = NULL;
        if (count) {
            f = malloc(len);
            if (!f)
                return ENOMEM;
            memcpy(f, val, len);
        }
        free(vs->filters);
        vs->filters = f;
        vs->nfilters = count;
        break;
    }
    case CAN_RAW_ERR_FILTER: {
        can_err_mask_t m;
        if (len != sizeof(m) || !val)
            return EINVAL;
        memcpy(&m, val, sizeof(m));
        vs->err_mask = m & CAN_ERR_MASK;
        break;
    }
    case CAN_RAW_LOOPBACK:
        if ((err = int_opt(val, len, &on)))
            return err;
        set_flag(vs, HV_OPT_LOOPBACK, on);
        break;
    case CAN_RAW_RECV_OWN_MSGS:
        if ((err = int_opt(val, len, &on)))
            return err;
        set_flag(vs, HV_OPT_RECV_OWN, on);
        break;
    case CAN_RAW_FD_FRAMES:
        if ((err = int_opt(val, len, &on)))
            return err;
        set_flag(vs, HV_OPT_FD_FRAMES, on);
        break;
    case CAN_RAW_JOIN_FILTERS:
        if ((err = int_opt(val, len, &on)))
            return err;
        set_flag(vs, HV_OPT_JOIN_FILTERS, on);
        break;
    default:
        return ENOPROTOOPT; /* CAN_RAW_XL_FRAMES and later are not emulated */
    }
    if (vs->bound) /* an unbound socket receives nothing; bind() sends the options */
        push_opts(vs);
    return 0;
}

EXPORT int setsockopt(int fd, int level, int name, const void *val, socklen_t len)
{
    struct vsock *vs = lookup(fd);
    if (vs && level == SOL_SOCKET && name == SO_RXQ_OVFL) {
        int r = get_setsockopt()(fd, level, name, val, len);
        if (r == 0 && val && len >= (socklen_t)sizeof(int))
            vs->rxq_ovfl = *(const int *)val != 0;
        return r;
    }
    if (!vs || level != SOL_CAN_RAW)
        return get_setsockopt()(fd, level, name, val, len);
    pthread_mutex_lock(&lock);
    int err = vs_setsockopt(vs, name, val, len);
    pthread_mutex_unlock(&lock);
    if (err) {
        errno = err;
        return -1;
    }
    return 0;
}

static int put_int(void *val, socklen_t *len, int v)
{
    if (!len || !val)
        return EFAULT;
    socklen_t n = *len > sizeof(int) ? sizeof(int) : *len;
    memcpy(val, &v, n);
    *len = n;
    return 0;
}

static int vs_getsockopt(struct vsock *vs, int name, void *val, socklen_t *len)
{
    if (!len)
        return EFAULT;
    switch (name) {
    case CAN_RAW_FILTER: {
        socklen_t need = vs->nfilters * sizeof(struct can_filter);
        if (*len < need) {
            *len = need; /* as the kernel: ERANGE and the size needed */
            return ERANGE;
        }
        if (need)
            memcpy(val, vs->filters, need);
        *len = need;
        return 0;
    }
    case CAN_RAW_ERR_FILTER: {
        socklen_t n = *len > sizeof(can_err_mask_t) ? sizeof(can_err_mask_t) : *len;
        memcpy(val, &vs->err_mask, n);
        *len = n;
        return 0;
    }
    case CAN_RAW_LOOPBACK:
        return put_int(val, len, !!(vs->flags & HV_OPT_LOOPBACK));
    case CAN_RAW_RECV_OWN_MSGS:
        return put_int(val, len, !!(vs->flags & HV_OPT_RECV_OWN));
    case CAN_RAW_FD_FRAMES:
        return put_int(val, len, !!(vs->flags & HV_OPT_FD_FRAMES));
    case CAN_RAW_JOIN_FILTERS:
        return put_int(val, len, !!(vs->flags & HV_OPT_JOIN_FILTERS));
    default:
        return ENOPROTOOPT;
    }
}

EXPORT int getsockopt(int fd, int level, int name, void *val, socklen_t *len)
{
    struct vsock *vs = lookup(fd);
    if (!vs)
        return get_getsockopt()(fd, level, name, val, len);
    int err;
    if (level == SOL_SOCKET && (name == SO_DOMAIN || name == SO_TYPE || name == SO_PROTOCOL)) {
        int v = name == SO_DOMAIN ? AF_CAN
                : name == SO_TYPE ? (vs->bcm ? SOCK_DGRAM : SOCK_RAW)
                                  : (vs->bcm ? CAN_BCM : CAN_RAW);
        err = put_int(val, len, v);
    } else if (level == SOL_CAN_RAW) {
        pthread_mutex_lock(&lock);
        err = vs_getsockopt(vs, name, val, len);
        pthread_mutex_unlock(&lock);
    } else {
        return get_getsockopt()(fd, level, name, val, len);
    }
    if (err) {
        errno = err;
        return -1;
    }
    return 0;
}

/* ---- interface names ---- */

EXPORT unsigned int if_nametoindex(const char *name)
{
    struct hv_iface_info it;
    if (name && find_iface(name, 0, &it))
        return (unsigned int)it.ifindex;
    return get_if_nametoindex()(name);
}

EXPORT char *if_indextoname(unsigned int ifindex, char buf[IF_NAMESIZE])
{
    struct hv_iface_info it;
    if (ifindex && find_iface(NULL, (int32_t)ifindex, &it)) {
        memcpy(buf, it.name, IFNAMSIZ);
        buf[IFNAMSIZ - 1] = 0;
        return buf;
    }
    return get_if_indextoname()(ifindex, buf);
}

/* The kernel's interfaces followed by the hub's; names are malloc'd so
 * glibc's if_freenameindex() frees the result as it frees its own. */
EXPORT struct if_nameindex *if_nameindex(void)
{
    struct iface_list *list = malloc(sizeof(*list));
    int hub = list ? hub_list(list) : 0;
    struct if_nameindex *kernel = get_if_nameindex()();
    size_t nk = 0;
    while (kernel && (kernel[nk].if_index || kernel[nk].if_name))
        nk++;
    struct if_nameindex *out = calloc(nk + (size_t)hub + 1, sizeof(*out));
    if (!out) {
        free(list);
        if (kernel)
            get_if_freenameindex()(kernel);
        errno = ENOBUFS;
        return NULL;
    }
    size_t n = 0;
    for (size_t i = 0; i < nk; i++, n++) {
        out[n].if_index = kernel[i].if_index;
        out[n].if_name = strdup(kernel[i].if_name);
    }
    for (int i = 0; i < hub; i++, n++) {
        out[n].if_index = (unsigned)list->info[i].ifindex;
        out[n].if_name = strndup(list->info[i].name, IFNAMSIZ - 1);
    }
    free(list);
    if (kernel)
        get_if_freenameindex()(kernel);
    for (size_t i = 0; i < n; i++) {
        if (!out[i].if_name) {
            if_freenameindex(out);
            errno = ENOBUFS;
            return NULL;
        }
    }
    return out;
}

/* The interface ioctls answer for hub interfaces on any fd (programs look
 * names up on whatever socket they have); anything else goes to libc. */
static bool iface_ioctl(unsigned long req, void *arg, int *result)
{
    struct ifreq *ifr = arg;
    struct hv_iface_info it;
    char name[IFNAMSIZ + 1];
    if (!ifr)
        return false;
    if (req == SIOCGIFNAME) {
        if (!find_iface(NULL, ifr->ifr_ifindex, &it))
            return false;
        memcpy(ifr->ifr_name, it.name, IFNAMSIZ);
        ifr->ifr_name[IFNAMSIZ - 1] = 0;
        *result = 0;
        return true;
    }
    memcpy(name, ifr->ifr_name, IFNAMSIZ);
    name[IFNAMSIZ] = 0;
    if (!find_iface(name, 0, &it))
        return false;
    switch (req) {
    case SIOCGIFINDEX:
        ifr->ifr_ifindex = it.ifindex;
        break;
    case SIOCGIFMTU:
        ifr->ifr_mtu = (int)it.mtu;
        break;
    case SIOCGIFFLAGS:
        ifr->ifr_flags = IFF_UP | IFF_RUNNING | IFF_NOARP;
        break;
    default:
        return false;
    }
    *result = 0;
    return true;
}

static int stamp_ioctl(struct vsock *vs, unsigned long req, void *arg)
{
    if (!vs->last_ts_ns) {
        errno = ENOENT; /* nothing received yet */
        return -1;
    }
    long long sec = (long long)(vs->last_ts_ns / 1000000000ull);
    long long nsec = (long long)(vs->last_ts_ns % 1000000000ull);
    if (req == SIOCGSTAMP_OLD) {
        struct timeval tv = { .tv_sec = (time_t)sec, .tv_usec = (suseconds_t)(nsec / 1000) };
        memcpy(arg, &tv, sizeof(tv));
    } else if (req == SIOCGSTAMPNS_OLD) {
        struct timespec ts = { .tv_sec = (time_t)sec, .tv_nsec = (long)nsec };
        memcpy(arg, &ts, sizeof(ts));
    } else {
        long long v[2] = { sec, req == HV_SIOCGSTAMP_NEW ? nsec / 1000 : nsec };
        memcpy(arg, v, sizeof(v));
    }
    return 0;
}

EXPORT int ioctl(int fd, unsigned long req, ...)
{
    va_list ap;
    va_start(ap, req);
    void *arg = va_arg(ap, void *);
    va_end(ap);
    int result;
    if (req == SIOCGIFINDEX || req == SIOCGIFNAME || req == SIOCGIFMTU || req == SIOCGIFFLAGS) {
        if (iface_ioctl(req, arg, &result))
            return result;
        return get_ioctl()(fd, req, arg);
    }
    struct vsock *vs = lookup(fd);
    if (vs && (req == SIOCGSTAMP_OLD || req == SIOCGSTAMPNS_OLD || req == HV_SIOCGSTAMP_NEW ||
               req == HV_SIOCGSTAMPNS_NEW))
        return stamp_ioctl(vs, req, arg);
    return get_ioctl()(fd, req, arg);
}

/* ---- data path ---- */

static size_t iov_total(const struct iovec *iov, int n)
{
    size_t t = 0;
    for (int i = 0; i < n; i++)
        t += iov[i].iov_len;
    return t;
}

/* Append the SO_RXQ_OVFL message AF_UNIX does not produce; 0 or MSG_CTRUNC. */
static int add_drop_cmsg(const struct msghdr *umsg, struct msghdr *mh, uint32_t drops)
{
    size_t used = mh->msg_controllen, need = CMSG_SPACE(sizeof(drops));
    if (!umsg->msg_control || umsg->msg_controllen < used + need)
        return MSG_CTRUNC;
    struct cmsghdr *c = (struct cmsghdr *)((char *)umsg->msg_control + used);
    memset(c, 0, need);
    c->cmsg_len = CMSG_LEN(sizeof(drops));
    c->cmsg_level = SOL_SOCKET;
    c->cmsg_type = SO_RXQ_OVFL;
    memcpy(CMSG_DATA(c), &drops, sizeof(drops));
    mh->msg_controllen = used + need;
    return 0;
}

/* Receive one frame into the caller's buffers, with what the kernel adds. */
static ssize_t vs_recv(struct vsock *vs, int fd, const struct iovec *iov, int iovcnt, int flags,
                       struct sockaddr *addr, socklen_t *addrlen, struct msghdr *umsg)
{
    if (vs->bcm) {
        /* BCM notifications arrive as plain bcm_msg_head messages. */
        struct msghdr mh = { .msg_iov = (struct iovec *)iov, .msg_iovlen = (size_t)iovcnt };
        if (umsg) {
            mh.msg_control = umsg->msg_control;
            mh.msg_controllen = umsg->msg_controllen;
        }
        ssize_t n = get_recvmsg()(fd, &mh, flags);
        if (n == 0 && iov_total(iov, iovcnt) > 0) {
            errno = ENODEV;
            return -1;
        }
        if (umsg && n >= 0) {
            umsg->msg_controllen = mh.msg_controllen;
            umsg->msg_flags = mh.msg_flags;
            umsg->msg_namelen = 0;
        }
        if (addrlen)
            *addrlen = 0;
        return n;
    }
    if (!vs->bound) {
        /* An unbound CAN_RAW socket is silent: it never becomes readable. */
        int fl = get_fcntl()(fd, F_GETFL);
        if ((flags & MSG_DONTWAIT) || (fl >= 0 && (fl & O_NONBLOCK))) {
            errno = EAGAIN;
            return -1;
        }
        for (;;)
            if (poll(NULL, 0, -1) < 0)
                return -1;
    }
    char buf[CANFD_MTU + sizeof(struct hv_rx_trailer)];
    struct iovec riov = { .iov_base = buf, .iov_len = sizeof(buf) };
    struct msghdr mh = { .msg_iov = &riov, .msg_iovlen = 1 };
    if (umsg) {
        mh.msg_control = umsg->msg_control;
        mh.msg_controllen = umsg->msg_controllen;
    }
    ssize_t n = get_recvmsg()(fd, &mh, flags & ~MSG_TRUNC);
    if (n < 0) {
        if (errno == ECONNRESET || errno == ENOTCONN || errno == EPIPE)
            errno = ENODEV;
        return -1;
    }
    if (n == 0) {
        errno = ENODEV; /* the hub is gone */
        return -1;
    }
    if ((size_t)n == sizeof(struct hv_hdr)) {
        struct hv_hdr h;
        memcpy(&h, buf, sizeof(h));
        if (h.magic == HV_MAGIC && h.op == HV_OP_GONE) {
            if (!(flags & MSG_PEEK)) {
                vs->bound = false; /* the interface was removed: unbound now */
                vs->ifindex = 0;
            }
            errno = ENODEV;
            return -1;
        }
    }
    if ((size_t)n != CAN_MTU + sizeof(struct hv_rx_trailer) &&
        (size_t)n != CANFD_MTU + sizeof(struct hv_rx_trailer)) {
        errno = EIO;
        return -1;
    }
    size_t flen = (size_t)n - sizeof(struct hv_rx_trailer);
    struct hv_rx_trailer tr;
    memcpy(&tr, buf + flen, sizeof(tr));
    size_t done = 0;
    for (int i = 0; i < iovcnt && done < flen; i++) {
        size_t k = iov[i].iov_len < flen - done ? iov[i].iov_len : flen - done;
        memcpy(iov[i].iov_base, buf + done, k);
        done += k;
    }
    if (!(flags & MSG_PEEK))
        vs->last_ts_ns = tr.ts_ns;
    struct sockaddr_can ca = { .can_family = AF_CAN, .can_ifindex = tr.ifindex };
    if (addr && addrlen) {
        memcpy(addr, &ca, *addrlen < RAW_MIN_NAMELEN ? *addrlen : RAW_MIN_NAMELEN);
        *addrlen = RAW_MIN_NAMELEN;
    }
    if (umsg) {
        if (umsg->msg_name) {
            memcpy(umsg->msg_name, &ca,
                   umsg->msg_namelen < RAW_MIN_NAMELEN ? umsg->msg_namelen : RAW_MIN_NAMELEN);
            umsg->msg_namelen = RAW_MIN_NAMELEN;
        }
        int extra = 0;
        if (vs->rxq_ovfl && tr.drops)
            extra = add_drop_cmsg(umsg, &mh, tr.drops);
        umsg->msg_controllen = mh.msg_controllen;
        umsg->msg_flags =
            (mh.msg_flags & ~MSG_TRUNC) | (int)tr.flags | extra | (done < flen ? MSG_TRUNC : 0);
    }
    return (ssize_t)done;
}

/* A message written to a CAN_BCM socket: the hub applies it and answers
 * with the errno the kernel's bcm_sendmsg() would give. */
static ssize_t bcm_send(struct vsock *vs, const struct iovec *iov, int iovcnt)
{
    const size_t cap = sizeof(struct hv_bcm_req) + sizeof(struct bcm_msg_head) + 256 * CANFD_MTU;
    size_t size = iov_total(iov, iovcnt);
    if (!vs->connected) {
        errno = ENOTCONN;
        return -1;
    }
    if (size < sizeof(struct bcm_msg_head) || size > cap - sizeof(struct hv_bcm_req)) {
        errno = EINVAL;
        return -1;
    }
    char *buf = malloc(cap);
    if (!buf) {
        errno = ENOMEM;
        return -1;
    }
    struct hv_bcm_req req = { { HV_MAGIC, HV_OP_BCM_MSG }, vs->token };
    memcpy(buf, &req, sizeof(req));
    size_t off = sizeof(req);
    for (int i = 0; i < iovcnt; i++) {
        memcpy(buf + off, iov[i].iov_base, iov[i].iov_len);
        off += iov[i].iov_len;
    }
    struct hv_reply rep;
    ssize_t n = hub_request(buf, off, &rep, sizeof(rep));
    free(buf);
    if (n != (ssize_t)sizeof(rep) || rep.hdr.op != HV_OP_REPLY) {
        errno = ENODEV;
        return -1;
    }
    if (rep.err) {
        errno = rep.err == HV_ERR_UNKNOWN_TOKEN ? ENODEV : rep.err;
        return -1;
    }
    return (ssize_t)size;
}

/* Check and send one frame; addr picks an interface as sendto() does. */
static ssize_t vs_send(struct vsock *vs, int fd, const struct iovec *iov, int iovcnt, int flags,
                       const struct sockaddr *addr, socklen_t alen)
{
    if (vs->bcm)
        return bcm_send(vs, iov, iovcnt);
    int32_t ifindex = vs->bound ? vs->ifindex : 0;
    if (addr) {
        const struct sockaddr_can *ca = (const struct sockaddr_can *)addr;
        if (alen < RAW_MIN_NAMELEN || ca->can_family != AF_CAN) {
            errno = EINVAL;
            return -1;
        }
        ifindex = ca->can_ifindex;
    }
    if (ifindex <= 0 || (!vs->bound && !addr)) {
        errno = ENXIO;
        return -1;
    }
    if (!vs->connected) {
        /* The kernel lets an unbound socket send with an address. */
        pthread_mutex_lock(&lock);
        int err = vs->connected ? 0 : hub_attach(vs, fd, HV_IFINDEX_TXONLY);
        pthread_mutex_unlock(&lock);
        if (err) {
            errno = ENXIO;
            return -1;
        }
    }
    size_t size = iov_total(iov, iovcnt);
    if (size != CAN_MTU && size != CANFD_MTU) {
        errno = EINVAL;
        return -1;
    }
    struct {
        struct hv_sendto_hdr hdr;
        union {
            struct can_frame cf;
            struct canfd_frame fd;
            char raw[CANFD_MTU];
        } f;
    } pkt;
    size_t off = 0;
    for (int i = 0; i < iovcnt; i++) {
        memcpy(pkt.f.raw + off, iov[i].iov_base, iov[i].iov_len);
        off += iov[i].iov_len;
    }
    uint32_t mtu = vs->mtu;
    if (ifindex != vs->ifindex) {
        struct hv_iface_info it;
        if (!find_iface(NULL, ifindex, &it)) {
            errno = ENXIO;
            return -1;
        }
        mtu = it.mtu;
    }
    if (size == CANFD_MTU && (!(vs->flags & HV_OPT_FD_FRAMES) || mtu != CANFD_MTU)) {
        errno = EINVAL;
        return -1;
    }
    if ((size == CAN_MTU && pkt.f.cf.len > CAN_MAX_DLEN) ||
        (size == CANFD_MTU && pkt.f.fd.len > CANFD_MAX_DLEN)) {
        errno = EINVAL;
        return -1;
    }
    const void *data = &pkt.f;
    size_t dlen = size;
    if (ifindex != vs->ifindex || vs->ifindex == 0) {
        pkt.hdr.ifindex = ifindex;
        pkt.hdr.magic = HV_MAGIC;
        data = &pkt;
        dlen = sizeof(pkt.hdr) + size;
    }
    ssize_t n = get_send()(fd, data, dlen, (flags & MSG_DONTWAIT) | MSG_NOSIGNAL);
    if (n < 0) {
        if (errno == EPIPE || errno == ECONNRESET || errno == ENOTCONN)
            errno = ENXIO;
        return -1;
    }
    return (ssize_t)size;
}

EXPORT ssize_t read(int fd, void *buf, size_t n)
{
    struct vsock *vs = lookup(fd);
    if (!vs)
        return get_read()(fd, buf, n);
    struct iovec iov = { buf, n };
    return vs_recv(vs, fd, &iov, 1, 0, NULL, NULL, NULL);
}

EXPORT ssize_t __read_chk(int fd, void *buf, size_t n, size_t buflen)
{
    if (n > buflen)
        abort(); /* what glibc's fortified read does on overflow */
    return read(fd, buf, n);
}

EXPORT ssize_t readv(int fd, const struct iovec *iov, int iovcnt)
{
    struct vsock *vs = lookup(fd);
    if (!vs)
        return get_readv()(fd, iov, iovcnt);
    return vs_recv(vs, fd, iov, iovcnt, 0, NULL, NULL, NULL);
}

EXPORT ssize_t recv(int fd, void *buf, size_t n, int flags)
{
    struct vsock *vs = lookup(fd);
    if (!vs)
        return get_recv()(fd, buf, n, flags);
    struct iovec iov = { buf, n };
    return vs_recv(vs, fd, &iov, 1, flags, NULL, NULL, NULL);
}

EXPORT ssize_t __recv_chk(int fd, void *buf, size_t n, size_t buflen, int flags)
{
    if (n > buflen)
        abort();
    return recv(fd, buf, n, flags);
}

EXPORT ssize_t recvfrom(int fd, void *buf, size_t n, int flags, __SOCKADDR_ARG uaddr,
                        socklen_t *alen)
{
    struct sockaddr *addr = SA(uaddr);
    struct vsock *vs = lookup(fd);
    if (!vs)
        return get_recvfrom()(fd, buf, n, flags, addr, alen);
    struct iovec iov = { buf, n };
    return vs_recv(vs, fd, &iov, 1, flags, addr, alen, NULL);
}

EXPORT ssize_t __recvfrom_chk(int fd, void *buf, size_t n, size_t buflen, int flags,
                              struct sockaddr *addr, socklen_t *alen)
{
    if (n > buflen)
        abort();
    return recvfrom(fd, buf, n, flags, addr, alen);
}

EXPORT ssize_t recvmsg(int fd, struct msghdr *msg, int flags)
{
    struct vsock *vs = lookup(fd);
    if (!vs)
        return get_recvmsg()(fd, msg, flags);
    return vs_recv(vs, fd, msg->msg_iov, (int)msg->msg_iovlen, flags, NULL, NULL, msg);
}

EXPORT ssize_t write(int fd, const void *buf, size_t n)
{
    struct vsock *vs = lookup(fd);
    if (!vs)
        return get_write()(fd, buf, n);
    struct iovec iov = { (void *)buf, n };
    return vs_send(vs, fd, &iov, 1, 0, NULL, 0);
}

EXPORT ssize_t writev(int fd, const struct iovec *iov, int iovcnt)
{
    struct vsock *vs = lookup(fd);
    if (!vs)
        return get_writev()(fd, iov, iovcnt);
    return vs_send(vs, fd, iov, iovcnt, 0, NULL, 0);
}

EXPORT ssize_t send(int fd, const void *buf, size_t n, int flags)
{
    struct vsock *vs = lookup(fd);
    if (!vs)
        return get_send()(fd, buf, n, flags);
    struct iovec iov = { (void *)buf, n };
    return vs_send(vs, fd, &iov, 1, flags, NULL, 0);
}

EXPORT ssize_t sendto(int fd, const void *buf, size_t n, int flags, __CONST_SOCKADDR_ARG uaddr,
                      socklen_t alen)
{
    const struct sockaddr *addr = SA_CONST(uaddr);
    struct vsock *vs = lookup(fd);
    if (!vs)
        return get_sendto()(fd, buf, n, flags, addr, alen);
    struct iovec iov = { (void *)buf, n };
    return vs_send(vs, fd, &iov, 1, flags, addr, alen);
}

EXPORT ssize_t sendmsg(int fd, const struct msghdr *msg, int flags)
{
    struct vsock *vs = lookup(fd);
    if (!vs)
        return get_sendmsg()(fd, msg, flags);
    return vs_send(vs, fd, msg->msg_iov, (int)msg->msg_iovlen, flags, msg->msg_name,
                   msg->msg_namelen);
}

/* The batch calls loop over the single-frame paths. As in the kernel's
 * do_recvmmsg(), a blocking recvmmsg() waits for every one of the vlen
 * messages unless MSG_WAITFORONE makes the later ones non-blocking, and the
 * timeout is checked only after each message has arrived. */
static int64_t ts_ns(const struct timespec *t)
{
    return (int64_t)t->tv_sec * 1000000000 + t->tv_nsec;
}

EXPORT int recvmmsg(int fd, struct mmsghdr *vec, unsigned int vlen, int flags,
                    struct timespec *timeout)
{
    struct vsock *vs = lookup(fd);
    if (!vs)
        return get_recvmmsg()(fd, vec, vlen, flags, timeout);
    struct timespec now;
    int64_t end = 0;
    if (timeout) {
        if (timeout->tv_sec < 0 || timeout->tv_nsec < 0 || timeout->tv_nsec >= 1000000000) {
            errno = EINVAL;
            return -1;
        }
        clock_gettime(CLOCK_MONOTONIC, &now);
        end = ts_ns(&now) + ts_ns(timeout);
    }
    int f = flags & ~MSG_WAITFORONE;
    unsigned int i = 0;
    while (i < vlen) {
        struct msghdr *m = &vec[i].msg_hdr;
        ssize_t n = vs_recv(vs, fd, m->msg_iov, (int)m->msg_iovlen, f, NULL, NULL, m);
        if (n < 0)
            return i ? (int)i : -1;
        vec[i++].msg_len = (unsigned int)n;
        if (flags & MSG_WAITFORONE)
            f |= MSG_DONTWAIT;
        if (timeout) {
            clock_gettime(CLOCK_MONOTONIC, &now);
            int64_t left = end - ts_ns(&now);
            if (left < 0)
                left = 0;
            timeout->tv_sec = (time_t)(left / 1000000000);
            timeout->tv_nsec = (long)(left % 1000000000);
            if (left == 0)
                break;
        }
    }
    return (int)i;
}

EXPORT int sendmmsg(int fd, struct mmsghdr *vec, unsigned int vlen, int flags)
{
    struct vsock *vs = lookup(fd);
    if (!vs)
        return get_sendmmsg()(fd, vec, vlen, flags);
    unsigned int i = 0;
    for (; i < vlen; i++) {
        const struct msghdr *m = &vec[i].msg_hdr;
        ssize_t n =
            vs_send(vs, fd, m->msg_iov, (int)m->msg_iovlen, flags, m->msg_name, m->msg_namelen);
        if (n < 0)
            return i ? (int)i : -1;
        vec[i].msg_len = (unsigned int)n;
    }
    return (int)i;
}
