/*
 * CAN_RAW semantics checks, written against the plain SocketCAN API so the
 * same program runs on kernel vcan or under the hilvcan preload.
 *
 * usage: can_semantics CASE [IFACE0 IFACE1 [CLASSIC_IFACE]]
 * Exit 0 when the case behaves as Linux CAN_RAW does; otherwise prints why.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <linux/can.h>
#include <linux/can/bcm.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <linux/sockios.h>
#include <net/if.h>
#include <poll.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/epoll.h>
#include <sys/ioctl.h>
#include <sys/select.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <time.h>
#include <unistd.h>

static const char *if0 = "vcan0", *if1 = "vcan1", *if_classic = "vcan2";

#define CHECK(cond, ...)                                                                           \
    do {                                                                                           \
        if (!(cond)) {                                                                             \
            int e_ = errno;                                                                        \
            fprintf(stderr, "FAIL %s:%d: ", __func__, __LINE__);                                   \
            fprintf(stderr, __VA_ARGS__);                                                          \
            fprintf(stderr, " [errno %d %s]\n", e_, strerror(e_));                                 \
            return 1;                                                                              \
        }                                                                                          \
    } while (0)

static int open_raw(const char *ifname, int type_flags)
{
    int s = socket(PF_CAN, SOCK_RAW | type_flags, CAN_RAW);
    if (s < 0)
        return -1;
    struct sockaddr_can addr = { .can_family = AF_CAN };
    if (ifname) {
        struct ifreq ifr;
        memset(&ifr, 0, sizeof(ifr));
        snprintf(ifr.ifr_name, sizeof(ifr.ifr_name), "%s", ifname);
        if (ioctl(s, SIOCGIFINDEX, &ifr) < 0) {
            close(s);
            return -1;
        }
        addr.can_ifindex = ifr.ifr_ifindex;
    }
    if (bind(s, (struct sockaddr *)&addr, sizeof(addr)) < 0) {
        int e = errno;
        close(s);
        errno = e;
        return -1;
    }
    return s;
}

static int set_int(int s, int opt, int v)
{
    return setsockopt(s, SOL_CAN_RAW, opt, &v, sizeof(v));
}

static int send_std(int s, canid_t id, uint8_t len)
{
    struct can_frame f;
    memset(&f, 0, sizeof(f));
    f.can_id = id;
    f.len = len;
    for (int i = 0; i < len && i < 8; i++)
        f.data[i] = (uint8_t)(0x10 + i);
    return write(s, &f, sizeof(f)) == (ssize_t)sizeof(f) ? 0 : -1;
}

/* Wait up to ms for s to become readable: 1 readable, 0 timeout, -1 error. */
static int readable(int s, int ms)
{
    struct pollfd p = { .fd = s, .events = POLLIN };
    int r = poll(&p, 1, ms);
    return r < 0 ? -1 : r > 0 && (p.revents & POLLIN);
}

/* Read one frame, or return -1 if none arrives within ms. */
static ssize_t recv_frame(int s, struct canfd_frame *f, int ms, int *msg_flags, int *ifindex)
{
    if (readable(s, ms) != 1)
        return -1;
    struct sockaddr_can addr;
    struct iovec iov = { .iov_base = f, .iov_len = sizeof(*f) };
    struct msghdr mh = {
        .msg_name = &addr, .msg_namelen = sizeof(addr), .msg_iov = &iov, .msg_iovlen = 1
    };
    memset(&addr, 0, sizeof(addr));
    ssize_t n = recvmsg(s, &mh, 0);
    if (msg_flags)
        *msg_flags = mh.msg_flags;
    if (ifindex)
        *ifindex = addr.can_ifindex;
    return n;
}

static int ifindex_of(const char *name)
{
    return (int)if_nametoindex(name);
}

/* ---- cases ---- */

static int case_loopback(void)
{
    int a = open_raw(if0, 0), b = open_raw(if0, 0);
    CHECK(a >= 0 && b >= 0, "open/bind %s", if0);
    CHECK(send_std(a, 0x123, 4) == 0, "write");
    struct can_frame f;
    CHECK(readable(b, 1000) == 1, "peer sees the frame");
    CHECK(read(b, &f, sizeof(f)) == CAN_MTU, "read returns CAN_MTU");
    CHECK(f.can_id == 0x123 && f.len == 4 && f.data[3] == 0x13, "frame content id=%x len=%d",
          f.can_id, f.len);
    CHECK(readable(a, 100) == 0, "sender does not get its own frame by default");
    /* A short buffer truncates as with the kernel: the prefix, and MSG_TRUNC from recvmsg. */
    CHECK(send_std(a, 0x124, 8) == 0 && send_std(a, 0x125, 8) == 0, "write");
    unsigned char head[8];
    CHECK(readable(b, 1000) == 1 && read(b, head, sizeof(head)) == (ssize_t)sizeof(head),
          "short read");
    CHECK(head[0] == 0x24 && head[1] == 0x01, "short read holds the frame's first bytes");
    struct iovec iov = { head, sizeof(head) };
    struct msghdr mh = { .msg_iov = &iov, .msg_iovlen = 1 };
    CHECK(readable(b, 1000) == 1 && recvmsg(b, &mh, 0) == (ssize_t)sizeof(head) &&
              (mh.msg_flags & MSG_TRUNC),
          "recvmsg into a short buffer sets MSG_TRUNC");
    /* recvfrom fills in the CAN address. */
    CHECK(send_std(a, 0x126, 1) == 0, "write");
    struct sockaddr_can from;
    socklen_t fl = sizeof(from);
    memset(&from, 0, sizeof(from));
    CHECK(readable(b, 1000) == 1 &&
              recvfrom(b, &f, sizeof(f), 0, (struct sockaddr *)&from, &fl) == CAN_MTU,
          "recvfrom");
    CHECK(from.can_family == AF_CAN && from.can_ifindex == ifindex_of(if0), "recvfrom address");
    close(a);
    close(b);
    return 0;
}

static int case_own_msgs(void)
{
    int a = open_raw(if0, 0), b = open_raw(if0, 0);
    CHECK(a >= 0 && b >= 0, "open/bind");
    CHECK(set_int(a, CAN_RAW_RECV_OWN_MSGS, 1) == 0, "RECV_OWN_MSGS");
    CHECK(send_std(a, 0x321, 2) == 0, "write");
    struct canfd_frame f;
    int flags = 0;
    CHECK(recv_frame(a, &f, 1000, &flags, NULL) == CAN_MTU, "own frame comes back");
    CHECK((flags & MSG_CONFIRM) && (flags & MSG_DONTROUTE), "own frame flags %#x", flags);
    CHECK(recv_frame(b, &f, 1000, &flags, NULL) == CAN_MTU, "peer frame");
    CHECK(!(flags & MSG_CONFIRM) && (flags & MSG_DONTROUTE), "peer frame flags %#x", flags);
    int v = 0;
    socklen_t l = sizeof(v);
    CHECK(getsockopt(a, SOL_CAN_RAW, CAN_RAW_RECV_OWN_MSGS, &v, &l) == 0 && v == 1, "getsockopt");
    close(a);
    close(b);
    return 0;
}

static int case_loopback_off(void)
{
    int a = open_raw(if0, 0), b = open_raw(if0, 0);
    CHECK(a >= 0 && b >= 0, "open/bind");
    CHECK(set_int(a, CAN_RAW_LOOPBACK, 0) == 0, "LOOPBACK off");
    CHECK(set_int(a, CAN_RAW_RECV_OWN_MSGS, 1) == 0, "RECV_OWN_MSGS");
    CHECK(send_std(a, 0x111, 1) == 0, "write");
    CHECK(readable(b, 200) == 0, "no local socket sees a frame sent with loopback off");
    CHECK(readable(a, 50) == 0, "not even the sender");
    close(a);
    close(b);
    return 0;
}

static int expect_ids(int s, const canid_t *want, int n)
{
    struct canfd_frame f;
    for (int i = 0; i < n; i++) {
        CHECK(recv_frame(s, &f, 1000, NULL, NULL) == CAN_MTU, "frame %d of %d", i + 1, n);
        CHECK(f.can_id == want[i], "frame %d: got %#x want %#x", i, f.can_id, want[i]);
    }
    CHECK(readable(s, 100) == 0, "no frames beyond the %d expected", n);
    return 0;
}

static int case_filters(void)
{
    int tx = open_raw(if0, 0);
    int plain = open_raw(if0, 0), inv = open_raw(if0, 0), sff = open_raw(if0, 0),
        none = open_raw(if0, 0);
    CHECK(tx >= 0 && plain >= 0 && inv >= 0 && sff >= 0 && none >= 0, "open/bind");
    struct can_filter f_plain = { 0x100, 0x700 };
    struct can_filter f_inv = { 0x123 | CAN_INV_FILTER, CAN_SFF_MASK };
    struct can_filter f_sff = { 0x123, CAN_SFF_MASK | CAN_EFF_FLAG };
    CHECK(setsockopt(plain, SOL_CAN_RAW, CAN_RAW_FILTER, &f_plain, sizeof(f_plain)) == 0, "filter");
    CHECK(setsockopt(inv, SOL_CAN_RAW, CAN_RAW_FILTER, &f_inv, sizeof(f_inv)) == 0, "inv filter");
    CHECK(setsockopt(sff, SOL_CAN_RAW, CAN_RAW_FILTER, &f_sff, sizeof(f_sff)) == 0, "sff filter");
    CHECK(setsockopt(none, SOL_CAN_RAW, CAN_RAW_FILTER, NULL, 0) == 0, "empty filter list");
    CHECK(setsockopt(plain, SOL_CAN_RAW, CAN_RAW_FILTER, &f_plain, 5) < 0 && errno == EINVAL,
          "odd filter length gives EINVAL");
    CHECK(send_std(tx, 0x123, 1) == 0 && send_std(tx, 0x223, 1) == 0 &&
              send_std(tx, 0x123 | CAN_EFF_FLAG, 1) == 0,
          "write");
    /* The plain mask has no CAN_EFF_FLAG, so the extended 0x123 passes too. */
    canid_t want_plain[] = { 0x123, 0x123 | CAN_EFF_FLAG };
    canid_t want_inv[] = { 0x223 }; /* the extended 0x123 matches the id, so is inverted away */
    canid_t want_sff[] = { 0x123 };
    if (expect_ids(plain, want_plain, 2) || expect_ids(inv, want_inv, 1) ||
        expect_ids(sff, want_sff, 1))
        return 1;
    CHECK(readable(none, 100) == 0, "socket with no filters receives nothing");
    struct can_filter got[4];
    socklen_t gl = sizeof(got);
    CHECK(getsockopt(plain, SOL_CAN_RAW, CAN_RAW_FILTER, got, &gl) == 0 &&
              gl == sizeof(struct can_filter) && got[0].can_id == 0x100 && got[0].can_mask == 0x700,
          "getsockopt filter round trip");
    struct can_filter two[2] = { { 1, 2 }, { 3, 4 } };
    CHECK(setsockopt(plain, SOL_CAN_RAW, CAN_RAW_FILTER, two, sizeof(two)) == 0, "two filters");
    gl = sizeof(struct can_filter);
    CHECK(getsockopt(plain, SOL_CAN_RAW, CAN_RAW_FILTER, got, &gl) < 0 && errno == ERANGE &&
              gl == sizeof(two),
          "short getsockopt buffer gives ERANGE and the size needed");
    close(tx);
    close(plain);
    close(inv);
    close(sff);
    close(none);
    return 0;
}

static int case_join_filters(void)
{
    int tx = open_raw(if0, 0), rx = open_raw(if0, 0), any = open_raw(if0, 0);
    CHECK(tx >= 0 && rx >= 0 && any >= 0, "open/bind");
    struct can_filter f[2] = { { 0x100, 0x700 }, { 0x020, 0x0F0 } };
    CHECK(setsockopt(rx, SOL_CAN_RAW, CAN_RAW_FILTER, f, sizeof(f)) == 0, "filters");
    CHECK(setsockopt(any, SOL_CAN_RAW, CAN_RAW_FILTER, f, sizeof(f)) == 0, "filters");
    CHECK(set_int(rx, CAN_RAW_JOIN_FILTERS, 1) == 0, "JOIN_FILTERS");
    CHECK(send_std(tx, 0x123, 1) == 0 && send_std(tx, 0x110, 1) == 0 && send_std(tx, 0x020, 1) == 0,
          "write");
    canid_t want_join[] = { 0x123 };
    canid_t want_any[] = { 0x123, 0x110, 0x020 };
    if (expect_ids(rx, want_join, 1) || expect_ids(any, want_any, 3))
        return 1;
    close(tx);
    close(rx);
    close(any);
    return 0;
}

static int case_error_frames(void)
{
    int tx = open_raw(if0, 0), busoff = open_raw(if0, 0), plain = open_raw(if0, 0);
    CHECK(tx >= 0 && busoff >= 0 && plain >= 0, "open/bind");
    can_err_mask_t m = CAN_ERR_BUSOFF;
    CHECK(setsockopt(busoff, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &m, sizeof(m)) == 0, "ERR_FILTER");
    CHECK(setsockopt(busoff, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &m, 2) < 0 && errno == EINVAL,
          "short ERR_FILTER gives EINVAL");
    CHECK(send_std(tx, CAN_ERR_FLAG | CAN_ERR_BUSOFF, CAN_ERR_DLC) == 0,
          "write bus-off error frame");
    CHECK(send_std(tx, CAN_ERR_FLAG | CAN_ERR_CRTL, CAN_ERR_DLC) == 0,
          "write controller error frame");
    CHECK(send_std(tx, 0x42, 1) == 0, "write data frame");
    canid_t want_busoff[] = { CAN_ERR_FLAG | CAN_ERR_BUSOFF, 0x42 };
    canid_t want_plain[] = { 0x42 };
    if (expect_ids(busoff, want_busoff, 2) || expect_ids(plain, want_plain, 1))
        return 1;
    close(tx);
    close(busoff);
    close(plain);
    return 0;
}

static int case_fd_frames(void)
{
    int tx = open_raw(if0, 0), fdrx = open_raw(if0, 0), classic = open_raw(if0, 0);
    CHECK(tx >= 0 && fdrx >= 0 && classic >= 0, "open/bind");
    struct canfd_frame f;
    memset(&f, 0, sizeof(f));
    f.can_id = 0x7ab;
    f.len = 48;
    f.flags = CANFD_BRS;
    f.data[47] = 0x5a;
    CHECK(write(tx, &f, CANFD_MTU) < 0 && errno == EINVAL,
          "FD write without CAN_RAW_FD_FRAMES is EINVAL");
    CHECK(set_int(tx, CAN_RAW_FD_FRAMES, 1) == 0 && set_int(fdrx, CAN_RAW_FD_FRAMES, 1) == 0,
          "FD_FRAMES");
    struct ifreq ifr;
    memset(&ifr, 0, sizeof(ifr));
    snprintf(ifr.ifr_name, sizeof(ifr.ifr_name), "%s", if0);
    CHECK(ioctl(tx, SIOCGIFMTU, &ifr) == 0 && ifr.ifr_mtu == CANFD_MTU, "SIOCGIFMTU is CANFD_MTU");
    CHECK(write(tx, &f, CANFD_MTU) == CANFD_MTU, "FD write");
    CHECK(send_std(tx, 0x12, 2) == 0, "classic write on an FD socket");
    struct canfd_frame r;
    CHECK(recv_frame(fdrx, &r, 1000, NULL, NULL) == CANFD_MTU, "FD socket gets the FD frame");
    CHECK(r.can_id == 0x7ab && r.len == 48 && r.data[47] == 0x5a && (r.flags & CANFD_BRS),
          "FD content");
    CHECK(recv_frame(fdrx, &r, 1000, NULL, NULL) == CAN_MTU,
          "FD socket gets classic frames as CAN_MTU");
    CHECK(recv_frame(classic, &r, 1000, NULL, NULL) == CAN_MTU && r.can_id == 0x12,
          "classic socket skips the FD frame and gets the classic one");
    CHECK(write(tx, &f, 10) < 0 && errno == EINVAL, "wrong-size write gives EINVAL");
    struct can_frame bad;
    memset(&bad, 0, sizeof(bad));
    bad.len = 9;
    CHECK(write(tx, &bad, sizeof(bad)) < 0 && errno == EINVAL, "classic len 9 gives EINVAL");
    f.len = 65;
    CHECK(write(tx, &f, CANFD_MTU) < 0 && errno == EINVAL, "FD len 65 gives EINVAL");
    int c = open_raw(if_classic, 0);
    CHECK(c >= 0, "bind %s", if_classic);
    CHECK(set_int(c, CAN_RAW_FD_FRAMES, 1) == 0, "FD_FRAMES on classic iface socket");
    f.len = 8;
    CHECK(write(c, &f, CANFD_MTU) < 0 && errno == EINVAL,
          "FD frame on an MTU-16 interface gives EINVAL");
    close(c);
    close(tx);
    close(fdrx);
    close(classic);
    return 0;
}

static int case_poll_epoll_select(void)
{
    int tx = open_raw(if0, 0), rx = open_raw(if0, 0);
    CHECK(tx >= 0 && rx >= 0, "open/bind");
    int ep = epoll_create1(0);
    struct epoll_event ev = { .events = EPOLLIN, .data.fd = rx }, out;
    CHECK(ep >= 0 && epoll_ctl(ep, EPOLL_CTL_ADD, rx, &ev) == 0, "epoll add");
    CHECK(epoll_wait(ep, &out, 1, 50) == 0, "epoll: nothing yet");
    CHECK(send_std(tx, 0x55, 1) == 0, "write");
    CHECK(epoll_wait(ep, &out, 1, 1000) == 1 && out.data.fd == rx && (out.events & EPOLLIN),
          "epoll wakes");
    fd_set set;
    FD_ZERO(&set);
    FD_SET(rx, &set);
    struct timeval tv = { 1, 0 };
    CHECK(select(rx + 1, &set, NULL, NULL, &tv) == 1 && FD_ISSET(rx, &set), "select sees it");
    struct can_frame f;
    CHECK(read(rx, &f, sizeof(f)) == CAN_MTU && f.can_id == 0x55, "read");
    CHECK(epoll_wait(ep, &out, 1, 50) == 0, "epoll quiet after the read");
    struct pollfd p = { .fd = tx, .events = POLLOUT };
    CHECK(poll(&p, 1, 100) == 1 && (p.revents & POLLOUT), "writable");
    close(ep);
    close(tx);
    close(rx);
    return 0;
}

static int case_nonblocking(void)
{
    int rx = open_raw(if0, SOCK_NONBLOCK), rx2 = open_raw(if0, 0), tx = open_raw(if0, 0);
    CHECK(rx >= 0 && rx2 >= 0 && tx >= 0, "open/bind");
    struct can_frame f;
    CHECK(read(rx, &f, sizeof(f)) < 0 && errno == EAGAIN, "SOCK_NONBLOCK read with nothing queued");
    CHECK(recv(rx2, &f, sizeof(f), MSG_DONTWAIT) < 0 && errno == EAGAIN, "MSG_DONTWAIT");
    CHECK(fcntl(rx2, F_SETFL, fcntl(rx2, F_GETFL) | O_NONBLOCK) == 0, "fcntl O_NONBLOCK");
    CHECK(read(rx2, &f, sizeof(f)) < 0 && errno == EAGAIN, "O_NONBLOCK read");
    CHECK(send_std(tx, 0x77, 1) == 0, "write");
    CHECK(readable(rx, 1000) == 1 && read(rx, &f, sizeof(f)) == CAN_MTU && f.can_id == 0x77,
          "then a frame");
    int d = dup(rx2);
    CHECK(d >= 0 && readable(d, 1000) == 1 && read(d, &f, sizeof(f)) == CAN_MTU,
          "dup'd fd reads frames");
    close(d);
    close(rx);
    close(rx2);
    close(tx);
    return 0;
}

static int case_isolation(void)
{
    int any = open_raw(NULL, 0), on0 = open_raw(if0, 0), on1 = open_raw(if1, 0);
    CHECK(any >= 0 && on0 >= 0 && on1 >= 0, "open/bind (any, %s, %s)", if0, if1);
    int i0 = ifindex_of(if0), i1 = ifindex_of(if1);
    CHECK(i0 > 0 && i1 > 0 && i0 != i1, "if_nametoindex %d %d", i0, i1);
    char name[IF_NAMESIZE];
    CHECK(if_indextoname((unsigned)i1, name) && strcmp(name, if1) == 0, "if_indextoname");
    struct if_nameindex *all = if_nameindex();
    CHECK(all != NULL, "if_nameindex");
    int listed = 0;
    for (struct if_nameindex *p = all; p->if_index || p->if_name; p++)
        listed += (strcmp(p->if_name, if0) == 0 && (int)p->if_index == i0) +
                  (strcmp(p->if_name, if1) == 0 && (int)p->if_index == i1);
    if_freenameindex(all);
    CHECK(listed == 2, "if_nameindex lists %s and %s", if0, if1);
    CHECK(send_std(on0, 0x100, 1) == 0 && send_std(on1, 0x101, 1) == 0, "write on both");
    struct canfd_frame f;
    int idx = 0;
    CHECK(recv_frame(any, &f, 1000, NULL, &idx) == CAN_MTU && f.can_id == 0x100 && idx == i0,
          "any: from %s", if0);
    CHECK(recv_frame(any, &f, 1000, NULL, &idx) == CAN_MTU && f.can_id == 0x101 && idx == i1,
          "any: from %s", if1);
    struct ifreq ifr = { .ifr_ifindex = idx };
    CHECK(ioctl(any, SIOCGIFNAME, &ifr) == 0 && strcmp(ifr.ifr_name, if1) == 0, "SIOCGIFNAME");
    /* Each bound socket only sent, on its own interface: neither hears anything. */
    CHECK(readable(on0, 100) == 0, "%s hears nothing from %s", if0, if1);
    CHECK(readable(on1, 100) == 0, "%s hears nothing from %s", if1, if0);
    /* A socket bound to all interfaces sends with an address. */
    struct can_frame cf = { .can_id = 0x102, .len = 0 };
    CHECK(write(any, &cf, sizeof(cf)) < 0 && errno == ENXIO,
          "write on an any-bound socket is ENXIO");
    struct sockaddr_can to = { .can_family = AF_CAN, .can_ifindex = i1 };
    CHECK(sendto(any, &cf, sizeof(cf), 0, (struct sockaddr *)&to, sizeof(to)) == CAN_MTU,
          "sendto %s", if1);
    CHECK(recv_frame(on1, &f, 1000, NULL, NULL) == CAN_MTU && f.can_id == 0x102,
          "sendto arrives on %s", if1);
    CHECK(readable(on0, 100) == 0, "and not on %s", if0);
    struct sockaddr_can me;
    socklen_t ml = sizeof(me);
    CHECK(getsockname(on1, (struct sockaddr *)&me, &ml) == 0 && me.can_family == AF_CAN &&
              me.can_ifindex == i1,
          "getsockname");
    close(any);
    close(on0);
    close(on1);
    return 0;
}

static int case_enodev(void)
{
    int s = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    CHECK(s >= 0, "socket");
    struct ifreq ifr;
    memset(&ifr, 0, sizeof(ifr));
    snprintf(ifr.ifr_name, sizeof(ifr.ifr_name), "nosuchcan9");
    CHECK(ioctl(s, SIOCGIFINDEX, &ifr) < 0 && errno == ENODEV, "SIOCGIFINDEX unknown name");
    CHECK(if_nametoindex("nosuchcan9") == 0, "if_nametoindex unknown name");
    struct sockaddr_can addr = { .can_family = AF_CAN, .can_ifindex = 0x7ffffff0 };
    CHECK(bind(s, (struct sockaddr *)&addr, sizeof(addr)) < 0 && errno == ENODEV,
          "bind to unknown ifindex");
    struct can_frame f = { .can_id = 1 };
    CHECK(write(s, &f, sizeof(f)) < 0 && errno == ENXIO, "write on an unbound socket is ENXIO");
    /* The socket is still usable after the failed bind. */
    addr.can_ifindex = ifindex_of(if0);
    CHECK(bind(s, (struct sockaddr *)&addr, sizeof(addr)) == 0, "bind after a failed bind");
    CHECK(write(s, &f, sizeof(f)) == CAN_MTU, "write after bind");
    close(s);
    return 0;
}

static int case_timestamps(void)
{
    int tx = open_raw(if0, 0), rx = open_raw(if0, 0), rxns = open_raw(if0, 0);
    CHECK(tx >= 0 && rx >= 0 && rxns >= 0, "open/bind");
    int on = 1;
    CHECK(setsockopt(rx, SOL_SOCKET, SO_TIMESTAMP, &on, sizeof(on)) == 0, "SO_TIMESTAMP");
    CHECK(setsockopt(rxns, SOL_SOCKET, SO_TIMESTAMPNS, &on, sizeof(on)) == 0, "SO_TIMESTAMPNS");
    struct timeval before, stamp;
    gettimeofday(&before, NULL);
    CHECK(send_std(tx, 0x99, 1) == 0, "write");
    struct can_frame f;
    char ctrl[256];
    struct iovec iov = { &f, sizeof(f) };
    struct msghdr mh = {
        .msg_iov = &iov, .msg_iovlen = 1, .msg_control = ctrl, .msg_controllen = sizeof(ctrl)
    };
    CHECK(readable(rx, 1000) == 1 && recvmsg(rx, &mh, 0) == CAN_MTU, "recvmsg");
    bool seen = false;
    for (struct cmsghdr *c = CMSG_FIRSTHDR(&mh); c; c = CMSG_NXTHDR(&mh, c)) {
        if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_TIMESTAMP) {
            memcpy(&stamp, CMSG_DATA(c), sizeof(stamp));
            seen = true;
        }
    }
    CHECK(seen, "SCM_TIMESTAMP control message");
    double d =
        (double)(stamp.tv_sec - before.tv_sec) + (double)(stamp.tv_usec - before.tv_usec) / 1e6;
    CHECK(d >= -0.001 && d < 1.0, "timestamp %.6f s after the send", d);
    struct timeval ioctl_tv;
    CHECK(ioctl(rx, SIOCGSTAMP, &ioctl_tv) == 0, "SIOCGSTAMP");
    d = (double)(ioctl_tv.tv_sec - before.tv_sec) +
        (double)(ioctl_tv.tv_usec - before.tv_usec) / 1e6;
    CHECK(d >= -0.001 && d < 1.0, "SIOCGSTAMP %.6f s after the send", d);
    mh.msg_controllen = sizeof(ctrl);
    CHECK(readable(rxns, 1000) == 1 && recvmsg(rxns, &mh, 0) == CAN_MTU, "recvmsg ns");
    seen = false;
    for (struct cmsghdr *c = CMSG_FIRSTHDR(&mh); c; c = CMSG_NXTHDR(&mh, c))
        seen |= c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_TIMESTAMPNS;
    CHECK(seen, "SCM_TIMESTAMPNS control message");
    struct timespec ts;
    CHECK(ioctl(rxns, SIOCGSTAMPNS, &ts) == 0 && ts.tv_sec >= before.tv_sec, "SIOCGSTAMPNS");
    int fresh = open_raw(if0, 0);
    CHECK(ioctl(fresh, SIOCGSTAMP, &ioctl_tv) < 0 && errno == ENOENT,
          "SIOCGSTAMP before any frame is ENOENT");
    close(fresh);
    close(tx);
    close(rx);
    close(rxns);
    return 0;
}

static int case_unbound_and_rebind(void)
{
    int s = socket(PF_CAN, SOCK_RAW, CAN_RAW), on0 = open_raw(if0, 0), on1 = open_raw(if1, 0);
    CHECK(s >= 0 && on0 >= 0 && on1 >= 0, "open");
    struct can_frame f = { .can_id = 0x31, .len = 1, .data = { 7 } };
    struct sockaddr_can to = { .can_family = AF_CAN, .can_ifindex = ifindex_of(if0) };
    CHECK(sendto(s, &f, sizeof(f), 0, (struct sockaddr *)&to, sizeof(to)) == CAN_MTU,
          "an unbound socket sends with an address");
    struct canfd_frame r;
    CHECK(recv_frame(on0, &r, 1000, NULL, NULL) == CAN_MTU && r.can_id == 0x31, "it arrives");
    CHECK(send_std(on0, 0x32, 0) == 0 && readable(s, 100) == 0,
          "an unbound socket receives nothing");
    CHECK(recv_frame(on0, &r, 50, NULL, NULL) < 0, "drain");
    struct sockaddr_can addr = { .can_family = AF_CAN, .can_ifindex = ifindex_of(if1) };
    CHECK(bind(s, (struct sockaddr *)&addr, sizeof(addr)) == 0, "bind %s", if1);
    CHECK(send_std(on1, 0x33, 0) == 0 && recv_frame(s, &r, 1000, NULL, NULL) == CAN_MTU &&
              r.can_id == 0x33,
          "bound: hears %s", if1);
    addr.can_ifindex = ifindex_of(if0);
    CHECK(bind(s, (struct sockaddr *)&addr, sizeof(addr)) == 0, "rebind to %s", if0);
    CHECK(send_std(on1, 0x34, 0) == 0 && send_std(on0, 0x35, 0) == 0, "write on both");
    CHECK(recv_frame(s, &r, 1000, NULL, NULL) == CAN_MTU && r.can_id == 0x35,
          "rebound: hears %s only, got %#x", if0, r.can_id);
    CHECK(readable(s, 100) == 0, "nothing from %s after the rebind", if1);
    addr.can_ifindex = -5;
    CHECK(bind(s, (struct sockaddr *)&addr, sizeof(addr)) < 0 && errno == ENODEV,
          "negative ifindex");
    close(s);
    close(on0);
    close(on1);
    return 0;
}

static int recv_batch(int rx, struct can_frame *in, unsigned int vlen, int flags, int *got)
{
    struct mmsghdr mi[8];
    struct iovec ii[8];
    memset(mi, 0, sizeof(mi));
    for (unsigned int i = 0; i < vlen; i++) {
        ii[i] = (struct iovec){ &in[i], sizeof(in[i]) };
        mi[i].msg_hdr.msg_iov = &ii[i];
        mi[i].msg_hdr.msg_iovlen = 1;
    }
    int n = recvmmsg(rx, mi, vlen, flags, NULL);
    for (int i = 0; i < n; i++)
        if (mi[i].msg_len != CAN_MTU || in[i].can_id != 0x400u + (canid_t)(*got + i))
            return -1;
    if (n > 0)
        *got += n;
    return n;
}

/* sendmmsg/recvmmsg. A blocking recvmmsg() waits for all vlen messages (the
 * kernel's do_recvmmsg); MSG_WAITFORONE returns what is there after the first. */
static int case_batch_calls(void)
{
    int tx = open_raw(if0, 0), rx = open_raw(if0, 0);
    CHECK(tx >= 0 && rx >= 0, "open/bind");
    struct can_frame out[4];
    struct mmsghdr mo[4];
    struct iovec io[4];
    memset(out, 0, sizeof(out));
    memset(mo, 0, sizeof(mo));
    for (int i = 0; i < 4; i++) {
        out[i].can_id = 0x400u + (canid_t)i;
        io[i] = (struct iovec){ &out[i], sizeof(out[i]) };
        mo[i].msg_hdr.msg_iov = &io[i];
        mo[i].msg_hdr.msg_iovlen = 1;
    }
    struct can_frame in[8];
    int got = 0;
    CHECK(sendmmsg(tx, mo, 4, 0) == 4, "sendmmsg");
    CHECK(readable(rx, 1000) == 1, "frames after the first sendmmsg");
    int n = recv_batch(rx, in, 4, 0, &got);
    CHECK(n == 4, "a blocking recvmmsg of 4 returned %d, not all 4", n);
    for (int i = 0; i < 4; i++)
        out[i].can_id = 0x404u + (canid_t)i;
    CHECK(sendmmsg(tx, mo, 4, 0) == 4, "sendmmsg again");
    while (got < 8) {
        CHECK(readable(rx, 1000) == 1, "frames after %d", got);
        n = recv_batch(rx, in, 8, MSG_WAITFORONE, &got);
        CHECK(n > 0 && got <= 8, "recvmmsg(MSG_WAITFORONE) returned %d at %d", n, got);
    }
    close(tx);
    close(rx);
    return 0;
}

/* Things done to a socket before bind() carry over, as with the kernel. */
static int case_before_bind(void)
{
    int s = socket(PF_CAN, SOCK_RAW, CAN_RAW), tx = open_raw(if0, 0), tx1 = open_raw(if1, 0);
    CHECK(s >= 0 && tx >= 0 && tx1 >= 0, "open");
    struct pollfd p = { .fd = s, .events = POLLIN | POLLOUT };
    CHECK(poll(&p, 1, 0) == 1 && p.revents == POLLOUT,
          "an unbound socket polls writable only (revents %#x)", p.revents);
    int ep = epoll_create1(0);
    struct epoll_event ev = { .events = EPOLLIN, .data.fd = s }, out;
    CHECK(ep >= 0 && epoll_ctl(ep, EPOLL_CTL_ADD, s, &ev) == 0, "epoll add before bind");
    struct sockaddr_can addr = { .can_family = AF_CAN, .can_ifindex = ifindex_of(if0) };
    CHECK(bind(s, (struct sockaddr *)&addr, sizeof(addr)) == 0, "bind");
    CHECK(send_std(tx, 0x41, 1) == 0, "write");
    CHECK(epoll_wait(ep, &out, 1, 1000) == 1 && out.data.fd == s,
          "the epoll set from before bind still works");
    /* Rebinding keeps what is already queued. */
    addr.can_ifindex = ifindex_of(if1);
    CHECK(bind(s, (struct sockaddr *)&addr, sizeof(addr)) == 0, "rebind to %s", if1);
    struct canfd_frame f;
    CHECK(recv_frame(s, &f, 1000, NULL, NULL) == CAN_MTU && f.can_id == 0x41,
          "frame queued before the rebind");
    CHECK(send_std(tx, 0x42, 1) == 0 && send_std(tx1, 0x43, 1) == 0, "write on both");
    CHECK(recv_frame(s, &f, 1000, NULL, NULL) == CAN_MTU && f.can_id == 0x43, "now on %s: got %#x",
          if1, f.can_id);
    CHECK(readable(s, 100) == 0, "nothing from %s", if0);
    /* A failed bind leaves the binding as it was. */
    addr.can_ifindex = 0x7ffffff0;
    CHECK(bind(s, (struct sockaddr *)&addr, sizeof(addr)) < 0 && errno == ENODEV,
          "bind to unknown ifindex");
    CHECK(send_std(tx1, 0x44, 1) == 0 && recv_frame(s, &f, 1000, NULL, NULL) == CAN_MTU &&
              f.can_id == 0x44,
          "still bound to %s", if1);
    close(ep);
    close(s);
    close(tx);
    close(tx1);
    return 0;
}

/* A reader that falls behind loses frames and learns how many via SO_RXQ_OVFL. */
static int case_drop_count(void)
{
    int tx = open_raw(if0, 0), slow = open_raw(if0, 0), probe = open_raw(if0, 0);
    CHECK(tx >= 0 && slow >= 0 && probe >= 0, "open/bind");
    int on = 1;
    CHECK(setsockopt(slow, SOL_SOCKET, SO_RXQ_OVFL, &on, sizeof(on)) == 0, "SO_RXQ_OVFL");
    struct can_filter marker_only = { 0x7FE, CAN_SFF_MASK };
    CHECK(setsockopt(probe, SOL_CAN_RAW, CAN_RAW_FILTER, &marker_only, sizeof(marker_only)) == 0,
          "filter");
    const int flood = 30000;
    for (int i = 0; i < flood; i++)
        CHECK(send_std(tx, 0x100, 8) == 0, "flood frame %d", i);
    CHECK(send_std(tx, 0x7FE, 0) == 0, "marker");
    struct canfd_frame f;
    /* Frames are routed in order, so once the probe has the marker the slow
     * socket has been offered every flood frame. */
    CHECK(recv_frame(probe, &f, 10000, NULL, NULL) == CAN_MTU && f.can_id == 0x7FE, "marker");
    int kept = 0;
    while (recv(slow, &f, sizeof(f), MSG_DONTWAIT) > 0)
        kept++;
    CHECK(kept > 0 && kept < flood + 1, "the slow reader kept %d of %d", kept, flood + 1);
    CHECK(send_std(tx, 0x7FF, 0) == 0, "last frame");
    char ctrl[128];
    struct can_frame cf;
    struct iovec iov = { &cf, sizeof(cf) };
    struct msghdr mh = {
        .msg_iov = &iov, .msg_iovlen = 1, .msg_control = ctrl, .msg_controllen = sizeof(ctrl)
    };
    CHECK(readable(slow, 1000) == 1 && recvmsg(slow, &mh, 0) == CAN_MTU && cf.can_id == 0x7FF,
          "last frame");
    uint32_t drops = 0;
    for (struct cmsghdr *c = CMSG_FIRSTHDR(&mh); c; c = CMSG_NXTHDR(&mh, c))
        if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_RXQ_OVFL)
            memcpy(&drops, CMSG_DATA(c), sizeof(drops));
    CHECK(drops == (uint32_t)(flood + 1 - kept), "SO_RXQ_OVFL says %u dropped, expected %d", drops,
          flood + 1 - kept);
    close(tx);
    close(slow);
    close(probe);
    return 0;
}

/* Bind, say so, then block in read until the interface or the hub goes away. */
static int case_wait_gone(void)
{
    int s = open_raw(if0, 0);
    CHECK(s >= 0, "open/bind");
    printf("bound\n");
    fflush(stdout);
    struct can_frame f;
    for (;;) {
        ssize_t n = read(s, &f, sizeof(f));
        if (n < 0) {
            printf("read error %s\n", strerror(errno));
            return errno == ENODEV ? 0 : 1;
        }
    }
}

/* Bind, wait for a line on stdin (the hub is restarted meanwhile), bind
 * again and send 0x55: a socket outlives its hub. */
static int case_rebind_after_restart(void)
{
    int s = open_raw(if0, 0);
    CHECK(s >= 0, "open/bind");
    printf("bound\n");
    fflush(stdout);
    char line[16];
    CHECK(fgets(line, sizeof(line), stdin) != NULL, "go line");
    struct can_frame f;
    CHECK(read(s, &f, sizeof(f)) < 0 && errno == ENODEV, "the old hub is gone");
    struct sockaddr_can addr = { .can_family = AF_CAN, .can_ifindex = ifindex_of(if0) };
    CHECK(addr.can_ifindex > 0, "%s exists in the new hub", if0);
    CHECK(bind(s, (struct sockaddr *)&addr, sizeof(addr)) == 0, "bind again");
    CHECK(send_std(s, 0x55, 1) == 0, "write via the new hub");
    close(s);
    return 0;
}

/* The interface is removed under a bound socket, then created again. */
static int case_iface_recreated(void)
{
    int s = open_raw(if0, 0);
    CHECK(s >= 0, "open/bind");
    printf("bound\n");
    fflush(stdout);
    struct can_frame f;
    CHECK(read(s, &f, sizeof(f)) < 0 && errno == ENODEV, "ENODEV when the interface goes");
    CHECK(readable(s, 200) == 0, "then silent, as an unbound socket");
    printf("unbound\n");
    fflush(stdout);
    char line[16];
    CHECK(fgets(line, sizeof(line), stdin) != NULL, "go line");
    struct sockaddr_can addr = { .can_family = AF_CAN, .can_ifindex = ifindex_of(if0) };
    CHECK(addr.can_ifindex > 0 && bind(s, (struct sockaddr *)&addr, sizeof(addr)) == 0,
          "bind to the new %s", if0);
    CHECK(send_std(s, 0x56, 1) == 0, "write");
    close(s);
    return 0;
}

static const char *self_path = "";

/* Open and configure a CAN socket, then execve() this program on it: the
 * new image must still see a CAN socket with the same binding and options. */
static int case_inherit(void)
{
    int s = open_raw(if0, 0);
    CHECK(s >= 0, "open/bind");
    struct can_filter f = { 0x120, 0x7F0 };
    CHECK(setsockopt(s, SOL_CAN_RAW, CAN_RAW_FILTER, &f, sizeof(f)) == 0, "filter");
    CHECK(set_int(s, CAN_RAW_RECV_OWN_MSGS, 1) == 0, "RECV_OWN_MSGS");
    int d = dup(s);
    CHECK(d >= 0, "dup");
    char fd_arg[16], dup_arg[16];
    snprintf(fd_arg, sizeof(fd_arg), "%d", s);
    snprintf(dup_arg, sizeof(dup_arg), "%d", d);
    execl(self_path, self_path, "inherited", if0, if1, fd_arg, dup_arg, (char *)NULL);
    CHECK(0, "execl %s", self_path);
}

static int case_inherited(int s, int d)
{
    struct can_filter got[2];
    socklen_t gl = sizeof(got);
    CHECK(getsockopt(s, SOL_CAN_RAW, CAN_RAW_FILTER, got, &gl) == 0 &&
              gl == sizeof(struct can_filter) && got[0].can_id == 0x120 && got[0].can_mask == 0x7F0,
          "the filter survived execve");
    int v = 0;
    socklen_t vl = sizeof(v);
    CHECK(getsockopt(d, SOL_CAN_RAW, CAN_RAW_RECV_OWN_MSGS, &v, &vl) == 0 && v == 1,
          "own msgs, via the dup");
    struct sockaddr_can me;
    socklen_t ml = sizeof(me);
    CHECK(getsockname(s, (struct sockaddr *)&me, &ml) == 0 && me.can_ifindex == ifindex_of(if0),
          "still on %s", if0);
    printf("ready\n");
    fflush(stdout);
    struct canfd_frame fr;
    int flags = 0;
    CHECK(recv_frame(s, &fr, 5000, &flags, NULL) == CAN_MTU && fr.can_id == 0x123,
          "filtered frame, got %#x", fr.can_id);
    CHECK(send_std(s, 0x124, 1) == 0, "write");
    CHECK(recv_frame(d, &fr, 2000, &flags, NULL) == CAN_MTU && fr.can_id == 0x124 &&
              (flags & MSG_CONFIRM),
          "own echo with MSG_CONFIRM");
    return 0;
}

/* A BCM message with up to two frames (a byte buffer: ISO C forbids
 * embedding bcm_msg_head's flexible array in a struct). */
#define BCM_MSG_MAX (sizeof(struct bcm_msg_head) + 2 * sizeof(struct can_frame))

static ssize_t bcm_write(int b, uint32_t opcode, uint32_t flags, uint32_t count, long ival1_us,
                         long ival2_us, canid_t id, uint32_t nframes, const canid_t *frame_ids)
{
    unsigned char buf[BCM_MSG_MAX];
    struct bcm_msg_head head;
    memset(buf, 0, sizeof(buf));
    memset(&head, 0, sizeof(head));
    head.opcode = opcode;
    head.flags = flags;
    head.count = count;
    head.ival1.tv_usec = ival1_us;
    head.ival2.tv_usec = ival2_us;
    head.can_id = id;
    head.nframes = nframes;
    memcpy(buf, &head, sizeof(head));
    for (uint32_t i = 0; i < nframes && i < 2; i++) {
        struct can_frame cf = { .can_id = frame_ids[i], .len = 1, .data = { (uint8_t)i } };
        memcpy(buf + sizeof(head) + i * sizeof(cf), &cf, sizeof(cf));
    }
    return write(b, buf, sizeof(head) + nframes * sizeof(struct can_frame));
}

/* The transmit side of CAN_BCM: one-shot and cyclic sends, TX_EXPIRED,
 * TX_READ/TX_STATUS, TX_DELETE and their errors. */
static int case_bcm_tx(void)
{
    int b = socket(PF_CAN, SOCK_DGRAM, CAN_BCM), rx = open_raw(if0, 0);
    CHECK(b >= 0 && rx >= 0, "open");
    struct sockaddr_can addr = { .can_family = AF_CAN, .can_ifindex = ifindex_of(if0) };
    CHECK(bcm_write(b, TX_SEND, 0, 0, 0, 0, 0, 1, (canid_t[]){ 0x10 }) < 0 && errno == ENOTCONN,
          "write before connect");
    CHECK(connect(b, (struct sockaddr *)&addr, sizeof(addr)) == 0, "connect");
    canid_t one[] = { 0x10 };
    CHECK(bcm_write(b, TX_SEND, 0, 0, 0, 0, 0, 1, one) > 0, "TX_SEND");
    struct canfd_frame f;
    int flags = 0;
    CHECK(recv_frame(rx, &f, 1000, &flags, NULL) == CAN_MTU && f.can_id == 0x10 &&
              (flags & MSG_DONTROUTE),
          "the TX_SEND frame, local");
    CHECK(bcm_write(b, TX_READ, 0, 0, 0, 0, 0x77, 0, NULL) < 0 && errno == EINVAL,
          "TX_READ of no task");
    canid_t two[] = { 0x78, 0x79 };
    CHECK(bcm_write(b, TX_SETUP, SETTIMER | STARTTIMER | TX_COUNTEVT, 3, 5000, 0, 0x77, 2, two) > 0,
          "TX_SETUP count 3");
    canid_t want[] = { 0x78, 0x79, 0x78 };
    if (expect_ids(rx, want, 3))
        return 1;
    unsigned char note[BCM_MSG_MAX];
    struct bcm_msg_head nh;
    struct can_frame nf;
    CHECK(readable(b, 1000) == 1 && read(b, note, sizeof(note)) == (ssize_t)sizeof(nh),
          "a notification");
    memcpy(&nh, note, sizeof(nh));
    CHECK(nh.opcode == TX_EXPIRED && nh.can_id == 0x77, "TX_EXPIRED when the count runs out");
    CHECK(bcm_write(b, TX_READ, 0, 0, 0, 0, 0x77, 0, NULL) > 0, "TX_READ");
    CHECK(readable(b, 1000) == 1 && read(b, note, sizeof(note)) == (ssize_t)sizeof(note),
          "TX_STATUS size");
    memcpy(&nh, note, sizeof(nh));
    memcpy(&nf, note + sizeof(nh) + sizeof(nf), sizeof(nf));
    CHECK(nh.opcode == TX_STATUS && nh.nframes == 2 && nf.can_id == 0x79, "TX_STATUS content");
    CHECK(bcm_write(b, TX_DELETE, 0, 0, 0, 0, 0x77, 0, NULL) > 0, "TX_DELETE");
    CHECK(bcm_write(b, TX_DELETE, 0, 0, 0, 0, 0x77, 0, NULL) < 0 && errno == EINVAL,
          "TX_DELETE again");
    CHECK(write(b, &note, 10) < 0 && errno == EINVAL, "short BCM message");
    CHECK(bind(b, (struct sockaddr *)&addr, sizeof(addr)) < 0 && errno == EOPNOTSUPP,
          "bind on BCM");
    close(b);
    close(rx);
    return 0;
}

/* Bind and then wait to be killed: a client that crashes. */
static int case_hang(void)
{
    int s = open_raw(if0, 0);
    CHECK(s >= 0, "open/bind");
    printf("bound\n");
    fflush(stdout);
    for (;;)
        pause();
}

struct named_case {
    const char *name;
    int (*fn)(void);
};

static const struct named_case cases[] = {
    { "loopback", case_loopback },
    { "own_msgs", case_own_msgs },
    { "loopback_off", case_loopback_off },
    { "filters", case_filters },
    { "join_filters", case_join_filters },
    { "error_frames", case_error_frames },
    { "fd_frames", case_fd_frames },
    { "poll_epoll_select", case_poll_epoll_select },
    { "nonblocking", case_nonblocking },
    { "interfaces", case_isolation },
    { "enodev", case_enodev },
    { "timestamps", case_timestamps },
    { "unbound_and_rebind", case_unbound_and_rebind },
    { "batch_calls", case_batch_calls },
    { "drop_count", case_drop_count },
    { "before_bind", case_before_bind },
    { "wait_gone", case_wait_gone },
    { "hang", case_hang },
    { "rebind_after_restart", case_rebind_after_restart },
    { "iface_recreated", case_iface_recreated },
    { "inherit", case_inherit },
    { "bcm_tx", case_bcm_tx },
};

int main(int argc, char **argv)
{
    self_path = argv[0];
    if (argc >= 6 && strcmp(argv[1], "inherited") == 0) {
        if0 = argv[2];
        if1 = argv[3];
        return case_inherited(atoi(argv[4]), atoi(argv[5]));
    }
    if (argc < 2) {
        fprintf(stderr, "usage: %s CASE [IFACE0 IFACE1 [CLASSIC_IFACE]]\n", argv[0]);
        return 2;
    }
    if (argc > 3) {
        if0 = argv[2];
        if1 = argv[3];
    }
    if (argc > 4)
        if_classic = argv[4];
    for (size_t i = 0; i < sizeof(cases) / sizeof(cases[0]); i++)
        if (strcmp(argv[1], cases[i].name) == 0)
            return cases[i].fn();
    fprintf(stderr, "unknown case %s\n", argv[1]);
    return 2;
}
