/*
 * Wire protocol between the userspace SocketCAN hub and its clients (the
 * LD_PRELOAD library and the python-can plugin, src/hilbench/vcan/protocol.py,
 * which mirrors every struct here; keep the two in step).
 *
 * Transport: AF_UNIX SOCK_SEQPACKET connections to <dir>/hub.sock, so one
 * packet is one message and the client's fd behaves like a CAN_RAW socket
 * for poll/select/epoll.
 *
 * A connection's first packet says what it is:
 *   HV_OP_BIND   -> a CAN socket. Hub answers hv_bind_reply, then the
 *                   connection carries frames: client->hub a bare can_frame
 *                   (16 bytes) or canfd_frame (72 bytes) for the bound
 *                   interface, or hv_sendto_hdr + frame for an explicit
 *                   interface; hub->client frame + hv_rx_trailer.
 *                   A BIND to an unknown interface is answered ENODEV but
 *                   keeps the connection as an unbound socket (the kernel
 *                   leaves a socket usable after a failed bind).
 *   anything else -> a one-shot request (list, up, down, setopt, rebind,
 *                   inject, shutdown) answered by one reply packet. SETOPT and
 *                   REBIND name their CAN socket by the token from its BIND,
 *                   so frames already queued to it stay where they are.
 */
#ifndef HILVCAN_PROTO_H
#define HILVCAN_PROTO_H

#include <linux/can.h>
#include <stdint.h>

/* "HVC2" little-endian; bump on any incompatible change so an old hub and a
 * new client refuse each other instead of misreading frames. */
#define HV_MAGIC           0x33435648u /* HVC3 */
#define HV_SOCK_NAME       "hub.sock"
#define HV_PID_NAME        "hub.pid"
#define HV_LOCK_NAME       "hub.lock"
#define HV_DEFAULT_BITRATE 500000u
#define HV_MAX_FILTERS     512
#define HV_MAX_IFACES      64
/* Interface indices live far above the kernel's so they never collide. */
#define HV_IFINDEX_BASE 0x4c430000
/* BIND to this: a socket that may send with sendto() but is not bound, so receives nothing. */
#define HV_IFINDEX_TXONLY (-1)

enum hv_op {
    HV_OP_BIND = 1,
    HV_OP_SETOPT = 2,
    HV_OP_LIST = 3,
    HV_OP_UP = 4,
    HV_OP_DOWN = 5,
    HV_OP_SHUTDOWN = 6,
    HV_OP_INJECT = 7,
    HV_OP_REBIND = 8,
    HV_OP_DESCRIBE = 10, /* state of the CAN socket with this inode (after execve) */
    HV_OP_GONE = 9,
    HV_OP_BCM_BIND = 11, /* first packet of a CAN_BCM socket (an hv_bind_req) */
    HV_OP_BCM_MSG = 12,
    /* one-shot: hv_bcm_req + a bcm_msg_head message */ /* hub -> CAN socket: its interface was removed (a bare hv_hdr) */
    /* Lockstep (src/hilbench/lockstep): is anything in flight? Answered err 0 when every
     * connection's queues are empty both ways, EBUSY otherwise (ifindex = how many
     * connections are busy). The asking connection stays open for further asks. */
    HV_OP_QUIET = 13,
    /* Lockstep, as HV_OP_QUIET but answered only once the hub has routed everything it
     * can read (at most HV_SETTLE_PASSES event passes later), and not counting frames
     * queued to the asker's own process (SO_PEERCRED): those the asker drains itself
     * after the answer. One ask and one drain settle a lockstep instant. */
    HV_OP_QUIET_SETTLED = 14,
    HV_OP_REPLY = 100,
};

#define HV_SETTLE_PASSES 16

/* hv_sockopts.flags */
#define HV_OPT_LOOPBACK     0x1u
#define HV_OPT_RECV_OWN     0x2u
#define HV_OPT_FD_FRAMES    0x4u
#define HV_OPT_JOIN_FILTERS 0x8u

struct hv_hdr {
    uint32_t magic;
    uint32_t op;
};

/* Socket options the hub needs for routing; filters follow as can_filter[]. */
struct hv_sockopts {
    uint32_t flags;
    uint32_t err_mask;
    uint32_t nfilters;
    uint32_t pad;
};

struct hv_bind_req {
    struct hv_hdr hdr;
    int32_t ifindex; /* 0 = all interfaces, HV_IFINDEX_TXONLY = none */
    uint32_t pad;
    uint64_t inode; /* the client socket's inode, so an exec'd image can find it */
    struct hv_sockopts opts;
    /* struct can_filter filters[opts.nfilters]; */
};

struct hv_setopt_req {
    struct hv_hdr hdr;
    uint64_t token;
    struct hv_sockopts opts;
    /* struct can_filter filters[opts.nfilters]; */
};

/* Move a CAN socket to another interface (bind() on a connected socket). */
struct hv_rebind_req {
    struct hv_hdr hdr;
    uint64_t token;
    int32_t ifindex;
    uint32_t pad;
    struct hv_sockopts opts;
    /* struct can_filter filters[opts.nfilters]; */
};

/* HV_OP_DESCRIBE; answered by hv_reply + hv_sockopts + can_filter[nfilters]. */
struct hv_describe_req {
    struct hv_hdr hdr;
    uint64_t inode;
};

/* HV_OP_BCM_MSG: what a CAN_BCM socket wrote, answered with the write's errno. */
struct hv_bcm_req {
    struct hv_hdr hdr;
    uint64_t token;
    /* struct bcm_msg_head + frames */
};

/* hv_reply.err for a SETOPT or REBIND token the hub does not know (it restarted). */
#define HV_ERR_UNKNOWN_TOKEN ESTALE

struct hv_reply {
    struct hv_hdr hdr; /* op = HV_OP_REPLY */
    int32_t err;       /* 0 or a positive errno */
    int32_t ifindex;
    uint32_t mtu;
    uint32_t pad;
    uint64_t token;
};

/* HV_OP_UP / HV_OP_DOWN */
struct hv_iface_req {
    struct hv_hdr hdr;
    char name[16];
    uint32_t mtu;     /* CAN_MTU or CANFD_MTU; 0 = CANFD_MTU */
    uint32_t bitrate; /* 0 = hub default */
};

/* HV_OP_INJECT: a frame "from the wire" (no local sender). */
struct hv_inject_req {
    struct hv_hdr hdr;
    int32_t ifindex;
    uint32_t pad;
    /* frame follows: can_frame or canfd_frame */
};

/* One entry of the HV_OP_LIST reply (after a struct hv_reply whose
 * ifindex field holds the entry count). */
struct hv_iface_info {
    char name[16];
    int32_t ifindex;
    uint32_t mtu;
    uint32_t bitrate;
    uint32_t clients;
    uint64_t frames;
    uint64_t bits;
    uint64_t drops;
    uint64_t recent_bits; /* bits in the load window ending now */
    uint64_t window_ns;   /* length of that window */
    uint64_t peak_bits;   /* most bits in any one bucket since the interface came up */
    uint64_t bucket_ns;   /* length of a bucket */
};

struct hv_sendto_hdr {
    int32_t ifindex;
    uint32_t magic; /* HV_MAGIC, guards against stray writes */
};

/* Appended to every frame the hub delivers to a client. */
struct hv_rx_trailer {
    uint64_t ts_ns;  /* CLOCK_REALTIME when the hub routed the frame */
    int32_t ifindex; /* interface the frame was seen on */
    uint32_t flags;  /* MSG_DONTROUTE | MSG_CONFIRM as the kernel sets them */
    uint32_t drops;  /* frames this socket has lost so far (SO_RXQ_OVFL) */
    uint32_t pad;
};

#endif
