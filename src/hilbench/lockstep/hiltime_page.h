/*
 * The lockstep time page: one mmap'd file per run, shared by the bench's runner
 * (which owns virtual time) and libhiltime.so in the DUT (which reports when the
 * DUT blocks and until when). src/hilbench/lockstep/page.py mirrors this layout; bump
 * HT_VERSION on any change so mismatched sides refuse each other.
 */
#ifndef HILTIME_PAGE_H
#define HILTIME_PAGE_H

#include <stdint.h>

#define HT_MAGIC       0x4d544c48u /* "HLTM" little-endian */
#define HT_VERSION     2u
#define HT_NO_DEADLINE INT64_MAX
#define HT_NOTE_LEN    160

enum ht_state {
    HT_NONE = 0,    /* no DUT has attached yet */
    HT_RUNNING = 1, /* the DUT is computing: virtual time must not move */
    HT_BLOCKED = 2, /* the DUT waits until deadline_ns or an fd event */
    HT_EXITED = 3,  /* the DUT's process ran its exit handlers */
};

struct ht_page {
    uint32_t magic;
    uint32_t version;
    /* Written by the runner. */
    int64_t vnow_ns;  /* virtual time since the run's t = 0 */
    int64_t epoch_ns; /* CLOCK_REALTIME at vnow 0 (a fixed date: recordings repeat) */
    int64_t mono0_ns; /* CLOCK_MONOTONIC/BOOTTIME at vnow 0 */
    /* Written by the preload. */
    int32_t pid;
    uint32_t state;         /* enum ht_state */
    uint64_t seq;           /* seqlock: odd while state/deadline change, +2 per change */
    int64_t deadline_ns;    /* valid while HT_BLOCKED; HT_NO_DEADLINE = fds only */
    uint64_t serial_rx;     /* bytes the DUT read from the serial port (pty in flight) */
    uint64_t waits;         /* interposed waits that blocked */
    uint32_t escapes;       /* things the preload saw but could not put on virtual time */
    uint32_t watch_serial;  /* the current wait watches the serial port for input */
    char note[HT_NOTE_LEN]; /* the first escape, in words */
};

/* page.py reads these offsets; keep the two in step. */
_Static_assert(__builtin_offsetof(struct ht_page, vnow_ns) == 8, "page layout");
_Static_assert(__builtin_offsetof(struct ht_page, pid) == 32, "page layout");
_Static_assert(__builtin_offsetof(struct ht_page, seq) == 40, "page layout");
_Static_assert(__builtin_offsetof(struct ht_page, escapes) == 72, "page layout");
_Static_assert(__builtin_offsetof(struct ht_page, note) == 80, "page layout");
_Static_assert(sizeof(struct ht_page) == 240, "page layout");

#endif
