/*
 * libhiltime.so: puts an unmodified, dynamically linked program on the bench's
 * virtual time (LD_PRELOAD). See README.md for what is covered and what escapes.
 *
 * Clocks read the shared page (hiltime_page.h). A wait with a timeout becomes
 * "blocked until virtual deadline D" in the page, and the real wait runs without
 * a timeout but with the run's wake FIFO added: the runner writes a byte to it
 * once virtual time has reached D. The preload never lets virtual time pass on
 * its own, so the program sees exactly the instants the runner steps through.
 *
 * Without HILTIME_PAGE in the environment the library is inert (pure pass-through).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/epoll.h>
#include <sys/eventfd.h>
#include <sys/mman.h>
#include <sys/ioctl.h>
#include <sys/select.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <sys/timerfd.h>
#include <time.h>
#include <unistd.h>

#include "hiltime_page.h"

#define EXPORT         __attribute__((visibility("default")))
#define NS             1000000000LL
#define MAX_TIMERS     64
#define MAX_EPOLLS     64
#define MAX_POLL_STACK 64
/* epoll data of the wake FIFO in a program's epoll set; filtered out of results. */
#define WAKE_TAG 0x48494c54494d4557ull

static struct ht_page *page;
/* A second process (a fork, or another program exec'd by one) runs on real time; it keeps
 * the page only to report it if it waits on a timeout, which would mix two clocks. */
static struct ht_page *shadow;
static int wake_fd = -1;
static int notify_fd = -1; /* written once per block, so the runner sleeps instead of spinning */
static dev_t serial_rdev;
static bool have_serial;

struct vtimer {
    int fd; /* the eventfd standing in for the timerfd; -1 = free slot */
    clockid_t clk;
    int64_t expiry; /* virtual ns; 0 = disarmed */
    int64_t interval;
};
static struct vtimer timers[MAX_TIMERS];
/* fds (below MAX_TRACKED_FD) open on the serial port, and epoll sets watching one: a
 * wait that does not watch the port leaves unread bytes unread, which is quiescent. */
#define MAX_TRACKED_FD 1024
static bool serial_fd[MAX_TRACKED_FD];
static bool epoll_watches_serial[MAX_TRACKED_FD];
static int epolls_with_wake[MAX_EPOLLS];
static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static pthread_key_t thread_key; /* its destructor counts a thread's exit */
static void thread_gone(void *unused);

/* ---- the real libc functions ---- */

static int (*real_clock_gettime)(clockid_t, struct timespec *);
static int (*real_gettimeofday)(struct timeval *, void *);
static int (*real_poll)(struct pollfd *, nfds_t, int);
static int (*real_ppoll)(struct pollfd *, nfds_t, const struct timespec *, const sigset_t *);
static int (*real_select)(int, fd_set *, fd_set *, fd_set *, struct timeval *);
static int (*real_pselect)(int, fd_set *, fd_set *, fd_set *, const struct timespec *,
                           const sigset_t *);
static int (*real_epoll_wait)(int, struct epoll_event *, int, int);
static int (*real_epoll_pwait)(int, struct epoll_event *, int, int, const sigset_t *);
static int (*real_epoll_ctl)(int, int, int, struct epoll_event *);
static int (*real_timerfd_create)(int, int);
static int (*real_timerfd_settime)(int, int, const struct itimerspec *, struct itimerspec *);
static int (*real_timerfd_gettime)(int, struct itimerspec *);
static ssize_t (*real_read)(int, void *, size_t);
static ssize_t (*real_read_chk)(int, void *, size_t, size_t);
static int (*real_close)(int);

static void *next_sym(const char *name)
{
    void *p = dlsym(RTLD_NEXT, name);
    if (!p) {
        fprintf(stderr, "libhiltime: libc has no %s\n", name);
        abort();
    }
    return p;
}

/* dlsym gives a void *; ISO C only lets it become a function pointer this way. */
#define LOAD(var, name) (*(void **)&(var) = next_sym(name))

static void escape(const char *fmt, ...)
{
    struct ht_page *p = page ? page : shadow;
    if (!p)
        return;
    if (__atomic_fetch_add(&p->escapes, 1, __ATOMIC_SEQ_CST) == 0) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(p->note, sizeof(p->note), fmt, ap);
        va_end(ap);
    }
}

/* A timed wait in a second process: on real time, so say so. */
static void secondary_wait(const char *call, bool timed)
{
    if (shadow && timed)
        escape("pid %d (not the DUT's main process) waits in %s() on real time; only one "
               "process can be on virtual time",
               (int)getpid(), call);
}

static void set_state(uint32_t state, int64_t deadline)
{
    /* A seqlock: seq is odd while the pair changes, so the runner never acts on a torn
     * (state, deadline) -- "blocked" with the deadline of a moment before or after. */
    __atomic_fetch_add(&page->seq, 1, __ATOMIC_SEQ_CST);
    __atomic_store_n(&page->deadline_ns, deadline, __ATOMIC_SEQ_CST);
    __atomic_store_n(&page->state, state, __ATOMIC_SEQ_CST);
    __atomic_fetch_add(&page->seq, 1, __ATOMIC_SEQ_CST);
    if (state != HT_RUNNING && notify_fd >= 0)
        (void)!write(notify_fd, "b", 1); /* full FIFO: the runner has wake-ups queued anyway */
}

static void on_exit_handler(void)
{
    if (page && page->pid == getpid())
        set_state(HT_EXITED, HT_NO_DEADLINE);
}

static void on_fork_child(void)
{
    /* Two processes cannot share one wait slot: the child is off virtual time. Harmless
     * unless it waits on a timeout (a shell's subshell that execs and exits is fine). */
    shadow = page;
    page = NULL;
}

__attribute__((constructor)) static void hiltime_init(void)
{
    LOAD(real_clock_gettime, "clock_gettime");
    LOAD(real_gettimeofday, "gettimeofday");
    LOAD(real_poll, "poll");
    LOAD(real_ppoll, "ppoll");
    LOAD(real_select, "select");
    LOAD(real_pselect, "pselect");
    LOAD(real_epoll_wait, "epoll_wait");
    LOAD(real_epoll_pwait, "epoll_pwait");
    LOAD(real_epoll_ctl, "epoll_ctl");
    LOAD(real_timerfd_create, "timerfd_create");
    LOAD(real_timerfd_settime, "timerfd_settime");
    LOAD(real_timerfd_gettime, "timerfd_gettime");
    LOAD(real_read, "read");
    LOAD(real_read_chk, "__read_chk");
    LOAD(real_close, "close");
    for (int i = 0; i < MAX_TIMERS; i++)
        timers[i].fd = -1;
    for (int i = 0; i < MAX_EPOLLS; i++)
        epolls_with_wake[i] = -1;

    const char *path = getenv("HILTIME_PAGE");
    if (!path || !*path)
        return;
    int fd = open(path, O_RDWR | O_CLOEXEC);
    if (fd < 0) {
        fprintf(stderr, "libhiltime: HILTIME_PAGE=%s: %s\n", path, strerror(errno));
        exit(70);
    }
    struct ht_page *p = mmap(NULL, sizeof(*p), PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    real_close(fd);
    if (p == MAP_FAILED || p->magic != HT_MAGIC || p->version != HT_VERSION) {
        fprintf(stderr, "libhiltime: HILTIME_PAGE=%s is not a version %u time page\n", path,
                HT_VERSION);
        exit(70);
    }
    const char *wake = getenv("HILTIME_WAKE");
    wake_fd = wake ? open(wake, O_RDWR | O_NONBLOCK | O_CLOEXEC) : -1;
    if (wake_fd < 0) {
        fprintf(stderr, "libhiltime: HILTIME_WAKE=%s: %s\n", wake ? wake : "(unset)",
                strerror(errno));
        exit(70);
    }
    const char *notify = getenv("HILTIME_NOTIFY");
    notify_fd = notify ? open(notify, O_RDWR | O_NONBLOCK | O_CLOEXEC) : -1;
    if (notify_fd < 0) {
        fprintf(stderr, "libhiltime: HILTIME_NOTIFY=%s: %s\n", notify ? notify : "(unset)",
                strerror(errno));
        exit(70);
    }
    const char *rdev = getenv("HILTIME_SERIAL_RDEV");
    if (rdev && *rdev) {
        serial_rdev = (dev_t)strtoull(rdev, NULL, 10);
        have_serial = true;
    }
    int32_t other = __atomic_load_n(&p->pid, __ATOMIC_SEQ_CST);
    /* The same pid again is an execve of the DUT: still one process. Another live pid
     * attached first: this one is a helper (e.g. a wrapper script's child) on real time. */
    if (other != 0 && other != getpid() && kill(other, 0) == 0) {
        shadow = p;
        return;
    }
    page = p;
    __atomic_store_n(&page->pid, (int32_t)getpid(), __ATOMIC_SEQ_CST);
    set_state(HT_RUNNING, HT_NO_DEADLINE);
    pthread_key_create(&thread_key, thread_gone);
    pthread_atfork(NULL, NULL, on_fork_child);
    atexit(on_exit_handler);
}

/* ---- serial port tracking ---- */

static bool is_serial_dev(int fd)
{
    struct stat st;
    return have_serial && fstat(fd, &st) == 0 && S_ISCHR(st.st_mode) && st.st_rdev == serial_rdev;
}

static int track_open(int fd)
{
    if (fd >= 0 && fd < MAX_TRACKED_FD && page) {
        int saved = errno;
        serial_fd[fd] = is_serial_dev(fd);
        errno = saved;
    }
    return fd;
}

static bool watched_serial(int fd)
{
    return fd >= 0 && fd < MAX_TRACKED_FD && serial_fd[fd];
}

#define OPEN_WRAPPER(name)                                                                         \
    EXPORT int name(const char *path, int flags, ...)                                              \
    {                                                                                              \
        static int (*real)(const char *, int, ...);                                                \
        if (!real)                                                                                 \
            LOAD(real, #name);                                                                     \
        va_list ap;                                                                                \
        va_start(ap, flags);                                                                       \
        mode_t mode = (flags & (O_CREAT | O_TMPFILE)) ? va_arg(ap, mode_t) : 0;                    \
        va_end(ap);                                                                                \
        return track_open(real(path, flags, mode));                                                \
    }
OPEN_WRAPPER(open)
OPEN_WRAPPER(open64)

#define OPENAT_WRAPPER(name)                                                                       \
    EXPORT int name(int dirfd, const char *path, int flags, ...)                                   \
    {                                                                                              \
        static int (*real)(int, const char *, int, ...);                                           \
        if (!real)                                                                                 \
            LOAD(real, #name);                                                                     \
        va_list ap;                                                                                \
        va_start(ap, flags);                                                                       \
        mode_t mode = (flags & (O_CREAT | O_TMPFILE)) ? va_arg(ap, mode_t) : 0;                    \
        va_end(ap);                                                                                \
        return track_open(real(dirfd, path, flags, mode));                                         \
    }
OPENAT_WRAPPER(openat)
OPENAT_WRAPPER(openat64)

EXPORT int __open_2(const char *path, int flags)
{
    static int (*real)(const char *, int);
    if (!real)
        LOAD(real, "__open_2");
    return track_open(real(path, flags));
}

EXPORT int __open64_2(const char *path, int flags)
{
    static int (*real)(const char *, int);
    if (!real)
        LOAD(real, "__open64_2");
    return track_open(real(path, flags));
}

EXPORT int epoll_ctl(int epfd, int op, int fd, struct epoll_event *ev)
{
    int r = real_epoll_ctl(epfd, op, fd, ev);
    if (r == 0 && page && watched_serial(fd) && epfd >= 0 && epfd < MAX_TRACKED_FD)
        epoll_watches_serial[epfd] = op != EPOLL_CTL_DEL;
    return r;
}

/* ---- virtual clocks ---- */

static int64_t vnow(void)
{
    return __atomic_load_n(&page->vnow_ns, __ATOMIC_SEQ_CST);
}

enum clock_kind { CLK_REAL, CLK_MONO, CLK_WALL };

static enum clock_kind kind_of(clockid_t clk)
{
    switch (clk) {
    case CLOCK_MONOTONIC:
    case CLOCK_MONOTONIC_RAW:
    case CLOCK_MONOTONIC_COARSE:
    case CLOCK_BOOTTIME:
    case CLOCK_BOOTTIME_ALARM:
        return CLK_MONO;
    case CLOCK_REALTIME:
    case CLOCK_REALTIME_COARSE:
    case CLOCK_REALTIME_ALARM:
    case CLOCK_TAI:
        return CLK_WALL;
    default:
        /* CPU-time clocks (the process's, a thread's, another pid's) stay real. */
        return CLK_REAL;
    }
}

/* Virtual ns of clock `k` at virtual time `v`. */
static int64_t clock_at(enum clock_kind k, int64_t v)
{
    return v + (k == CLK_WALL ? page->epoch_ns : page->mono0_ns);
}

static struct timespec to_ts(int64_t ns)
{
    struct timespec ts = { .tv_sec = ns / NS, .tv_nsec = ns % NS };
    return ts;
}

static int64_t from_ts(const struct timespec *ts)
{
    return (int64_t)ts->tv_sec * NS + ts->tv_nsec;
}

EXPORT int clock_gettime(clockid_t clk, struct timespec *ts)
{
    enum clock_kind k = page ? kind_of(clk) : CLK_REAL;
    if (k == CLK_REAL)
        return real_clock_gettime(clk, ts);
    *ts = to_ts(clock_at(k, vnow()));
    return 0;
}

EXPORT int __clock_gettime(clockid_t clk, struct timespec *ts)
{
    return clock_gettime(clk, ts);
}

EXPORT int gettimeofday(struct timeval *tv, void *tz)
{
    if (!page)
        return real_gettimeofday(tv, tz);
    int64_t ns = clock_at(CLK_WALL, vnow());
    tv->tv_sec = ns / NS;
    tv->tv_usec = (ns % NS) / 1000;
    return 0;
}

EXPORT time_t time(time_t *out)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    if (out)
        *out = ts.tv_sec;
    return ts.tv_sec;
}

EXPORT int timespec_get(struct timespec *ts, int base)
{
    if (base != TIME_UTC)
        return 0;
    return clock_gettime(CLOCK_REALTIME, ts) == 0 ? base : 0;
}

/* ---- virtual timerfds (eventfds the preload ticks; an eventfd reads like a timerfd) ---- */

/* The timer standing behind `fd`; `fd` -1 finds a free slot. */
static struct vtimer *timer_of(int fd)
{
    if (fd < -1)
        return NULL;
    for (int i = 0; i < MAX_TIMERS; i++)
        if (timers[i].fd == fd)
            return &timers[i];
    return NULL;
}

/* Post every expiry up to now to its eventfd; caller holds `lock`. */
static void fire_timers_locked(int64_t now)
{
    for (int i = 0; i < MAX_TIMERS; i++) {
        struct vtimer *t = &timers[i];
        if (t->fd < 0 || t->expiry == 0 || t->expiry > now)
            continue;
        uint64_t n = 1;
        if (t->interval > 0) {
            n += (uint64_t)((now - t->expiry) / t->interval);
            t->expiry += (int64_t)n * t->interval;
        } else {
            t->expiry = 0;
        }
        if (write(t->fd, &n, sizeof(n)) != (ssize_t)sizeof(n))
            escape("timerfd %d: cannot post %llu expirations", t->fd, (unsigned long long)n);
    }
}

static void fire_timers(void)
{
    pthread_mutex_lock(&lock);
    fire_timers_locked(vnow());
    pthread_mutex_unlock(&lock);
}

static int64_t next_timer(void)
{
    int64_t best = HT_NO_DEADLINE;
    pthread_mutex_lock(&lock);
    for (int i = 0; i < MAX_TIMERS; i++)
        if (timers[i].fd >= 0 && timers[i].expiry != 0 && timers[i].expiry < best)
            best = timers[i].expiry;
    pthread_mutex_unlock(&lock);
    return best;
}

EXPORT int timerfd_create(int clk, int flags)
{
    enum clock_kind k = page ? kind_of(clk) : CLK_REAL;
    if (k == CLK_REAL) {
        secondary_wait("timerfd_create", kind_of(clk) != CLK_REAL);
        return real_timerfd_create(clk, flags);
    }
    if (flags & ~(TFD_NONBLOCK | TFD_CLOEXEC)) {
        errno = EINVAL;
        return -1;
    }
    int efl =
        ((flags & TFD_NONBLOCK) ? EFD_NONBLOCK : 0) | ((flags & TFD_CLOEXEC) ? EFD_CLOEXEC : 0);
    int fd = eventfd(0, efl);
    if (fd < 0)
        return -1;
    pthread_mutex_lock(&lock);
    struct vtimer *t = timer_of(-1);
    if (t) {
        t->fd = fd;
        t->clk = clk;
        t->expiry = 0;
        t->interval = 0;
    }
    pthread_mutex_unlock(&lock);
    if (!t) {
        real_close(fd);
        escape("more than %d timerfds", MAX_TIMERS);
        errno = EMFILE;
        return -1;
    }
    return fd;
}

static void timer_value(const struct vtimer *t, int64_t now, struct itimerspec *out)
{
    int64_t left = t->expiry == 0 ? 0 : t->expiry - now;
    out->it_value = to_ts(left > 0 ? left : (t->expiry ? 1 : 0));
    out->it_interval = to_ts(t->interval);
}

EXPORT int timerfd_settime(int fd, int flags, const struct itimerspec *nv, struct itimerspec *old)
{
    pthread_mutex_lock(&lock);
    struct vtimer *t = page && fd >= 0 ? timer_of(fd) : NULL;
    if (!t) {
        pthread_mutex_unlock(&lock);
        return real_timerfd_settime(fd, flags, nv, old);
    }
    int64_t now = vnow();
    if (!nv || nv->it_value.tv_nsec < 0 || nv->it_value.tv_nsec >= NS ||
        nv->it_interval.tv_nsec < 0 || nv->it_interval.tv_nsec >= NS) {
        pthread_mutex_unlock(&lock);
        errno = EINVAL;
        return -1;
    }
    if (old)
        timer_value(t, now, old);
    /* As the kernel does: re-arming discards expirations not yet read. */
    uint64_t junk;
    struct pollfd pf = { .fd = fd, .events = POLLIN, .revents = 0 };
    if (real_poll(&pf, 1, 0) > 0)
        (void)!real_read(fd, &junk, sizeof(junk));
    int64_t value = from_ts(&nv->it_value);
    t->interval = from_ts(&nv->it_interval);
    if (value == 0) {
        t->expiry = 0;
    } else if (flags & TFD_TIMER_ABSTIME) {
        int64_t at = value - clock_at(kind_of(t->clk), 0);
        t->expiry = at > 0 ? at : 1; /* a past absolute time fires at the next wait */
        if (t->expiry <= now)
            fire_timers_locked(now);
    } else {
        t->expiry = now + value;
    }
    pthread_mutex_unlock(&lock);
    return 0;
}

EXPORT int timerfd_gettime(int fd, struct itimerspec *cur)
{
    pthread_mutex_lock(&lock);
    struct vtimer *t = page && fd >= 0 ? timer_of(fd) : NULL;
    if (!t) {
        pthread_mutex_unlock(&lock);
        return real_timerfd_gettime(fd, cur);
    }
    timer_value(t, vnow(), cur);
    pthread_mutex_unlock(&lock);
    return 0;
}

/* ---- blocking: report the deadline, wait for an fd or the runner's wake ---- */

/* Every thread of the DUT has a slot; the page says BLOCKED only while all live threads
 * are in an interposed wait, with the earliest of their deadlines. A thread stuck in an
 * uninterposed wait (a futex, a blocking read) keeps the DUT "running", so virtual time
 * stops and the runner reports the escape instead of mixing clocks. */
#define MAX_THREADS 256
struct tslot {
    bool used, blocked, watching;
    int64_t deadline;
};
static struct tslot tslots[MAX_THREADS];
static int live_threads = 1; /* the main thread; pthread_create adds the others */
static int blocked_threads;
static __thread int my_slot = -1;

/* Caller holds `lock`. */
static void publish_locked(void)
{
    if (blocked_threads > 0 && blocked_threads >= live_threads) {
        int64_t d = HT_NO_DEADLINE;
        bool watching = false;
        for (int i = 0; i < MAX_THREADS; i++) {
            if (tslots[i].used && tslots[i].blocked) {
                d = tslots[i].deadline < d ? tslots[i].deadline : d;
                watching |= tslots[i].watching;
            }
        }
        __atomic_store_n(&page->watch_serial, watching ? 1u : 0u, __ATOMIC_SEQ_CST);
        set_state(HT_BLOCKED, d);
    } else {
        set_state(HT_RUNNING, HT_NO_DEADLINE);
    }
}

static struct tslot *my_tslot_locked(void)
{
    if (my_slot < 0) {
        for (int i = 0; i < MAX_THREADS; i++) {
            if (!tslots[i].used) {
                tslots[i] = (struct tslot){ .used = true };
                my_slot = i;
                break;
            }
        }
    }
    return my_slot >= 0 ? &tslots[my_slot] : NULL;
}

static void block_begin(int64_t deadline, bool watching)
{
    pthread_mutex_lock(&lock);
    struct tslot *t = my_tslot_locked();
    if (t) {
        t->blocked = true;
        t->deadline = deadline;
        t->watching = watching;
        blocked_threads++;
    } else {
        escape("more than %d threads wait at once", MAX_THREADS);
    }
    publish_locked();
    pthread_mutex_unlock(&lock);
}

static void block_end(void)
{
    pthread_mutex_lock(&lock);
    struct tslot *t = my_slot >= 0 ? &tslots[my_slot] : NULL;
    if (t && t->blocked) {
        t->blocked = false;
        blocked_threads--;
    }
    publish_locked();
    pthread_mutex_unlock(&lock);
}

/* ---- threads: counted, so that one running thread keeps virtual time still ---- */

static void thread_gone(void *unused)
{
    (void)unused;
    pthread_mutex_lock(&lock);
    live_threads--;
    if (my_slot >= 0) {
        if (tslots[my_slot].blocked)
            blocked_threads--;
        tslots[my_slot].used = false;
        my_slot = -1;
    }
    if (page)
        publish_locked();
    pthread_mutex_unlock(&lock);
}

struct trampoline {
    void *(*fn)(void *);
    void *arg;
};

static void *thread_start(void *p)
{
    struct trampoline t = *(struct trampoline *)p;
    free(p);
    pthread_setspecific(thread_key, (void *)1); /* non-NULL: the destructor runs at exit */
    return t.fn(t.arg);
}

EXPORT int pthread_create(pthread_t *th, const pthread_attr_t *attr, void *(*fn)(void *), void *arg)
{
    static int (*real)(pthread_t *, const pthread_attr_t *, void *(*)(void *), void *);
    if (!real)
        LOAD(real, "pthread_create");
    if (!page)
        return real(th, attr, fn, arg);
    struct trampoline *t = malloc(sizeof(*t));
    if (!t)
        return EAGAIN;
    t->fn = fn;
    t->arg = arg;
    /* Counted as running from now: the runner must not see "all blocked" while it starts. */
    pthread_mutex_lock(&lock);
    live_threads++;
    pthread_mutex_unlock(&lock);
    int r = real(th, attr, thread_start, t);
    if (r != 0) {
        free(t);
        pthread_mutex_lock(&lock);
        live_threads--;
        publish_locked();
        pthread_mutex_unlock(&lock);
    }
    return r;
}

static void drain_wake(void)
{
    char buf[64];
    while (real_read(wake_fd, buf, sizeof(buf)) > 0) {
    }
}

/* The deadline to report: the caller's, or an earlier armed timer's. */
static int64_t effective_deadline(int64_t deadline)
{
    int64_t t = next_timer();
    return t < deadline ? t : deadline;
}

static int64_t deadline_after_ms(int timeout_ms)
{
    return timeout_ms < 0 ? HT_NO_DEADLINE : vnow() + (int64_t)timeout_ms * 1000000LL;
}

static int64_t deadline_after_ts(const struct timespec *ts)
{
    return ts ? vnow() + from_ts(ts) : HT_NO_DEADLINE;
}

/* poll/ppoll with the wake FIFO appended; `sigmask` NULL means poll(). */
static int vpoll(struct pollfd *fds, nfds_t n, int64_t deadline, const sigset_t *sigmask,
                 bool use_ppoll)
{
    struct pollfd stack[MAX_POLL_STACK + 1];
    struct pollfd *local = n < MAX_POLL_STACK ? stack : malloc((n + 1) * sizeof(*local));
    if (!local) {
        errno = ENOMEM;
        return -1;
    }
    static const struct timespec zero = { 0, 0 };
    int r;
    for (;;) {
        fire_timers();
        r = use_ppoll ? real_ppoll(fds, n, &zero, sigmask) : real_poll(fds, n, 0);
        if (r != 0)
            break;
        int64_t now = vnow();
        if (now >= deadline)
            break;
        int64_t d = effective_deadline(deadline);
        if (d <= now)
            continue; /* a timer is due: post it and look again */
        memcpy(local, fds, n * sizeof(*fds));
        local[n] = (struct pollfd){ .fd = wake_fd, .events = POLLIN, .revents = 0 };
        bool watching = false;
        for (nfds_t i = 0; i < n; i++)
            watching |= (fds[i].events & POLLIN) && watched_serial(fds[i].fd);
        __atomic_fetch_add(&page->waits, 1, __ATOMIC_RELAXED);
        block_begin(d, watching);
        r = use_ppoll ? real_ppoll(local, n + 1, NULL, sigmask) : real_poll(local, n + 1, -1);
        int saved = errno;
        block_end();
        drain_wake();
        errno = saved;
        if (r < 0)
            break;
        int user = r - (local[n].revents ? 1 : 0);
        if (user > 0) {
            for (nfds_t i = 0; i < n; i++)
                fds[i].revents = local[i].revents;
            r = user;
            break;
        }
    }
    if (local != stack)
        free(local);
    return r;
}

EXPORT int poll(struct pollfd *fds, nfds_t n, int timeout)
{
    if (!page || timeout == 0) {
        secondary_wait("poll", timeout != 0);
        return real_poll(fds, n, timeout);
    }
    return vpoll(fds, n, deadline_after_ms(timeout), NULL, false);
}

EXPORT int __poll_chk(struct pollfd *fds, nfds_t n, int timeout, size_t fdslen)
{
    (void)fdslen;
    return poll(fds, n, timeout);
}

EXPORT int ppoll(struct pollfd *fds, nfds_t n, const struct timespec *tmo, const sigset_t *sigmask)
{
    if (!page || (tmo && tmo->tv_sec == 0 && tmo->tv_nsec == 0)) {
        secondary_wait("ppoll", !(tmo && tmo->tv_sec == 0 && tmo->tv_nsec == 0));
        return real_ppoll(fds, n, tmo, sigmask);
    }
    return vpoll(fds, n, deadline_after_ts(tmo), sigmask, true);
}

EXPORT int __ppoll_chk(struct pollfd *fds, nfds_t n, const struct timespec *tmo,
                       const sigset_t *sigmask, size_t fdslen)
{
    (void)fdslen;
    return ppoll(fds, n, tmo, sigmask);
}

static void copy_set(fd_set *dst, const fd_set *src)
{
    if (src)
        *dst = *src;
    else
        FD_ZERO(dst);
}

static int vselect(int nfds, fd_set *rd, fd_set *wr, fd_set *ex, int64_t deadline,
                   const sigset_t *sigmask, bool use_pselect)
{
    if (wake_fd >= FD_SETSIZE) {
        escape("select(): the wake fd %d does not fit an fd_set", wake_fd);
        errno = EINVAL;
        return -1;
    }
    static const struct timespec zero = { 0, 0 };
    fd_set r0, w0, e0, r1, w1, e1;
    copy_set(&r0, rd);
    copy_set(&w0, wr);
    copy_set(&e0, ex);
    for (;;) {
        fire_timers();
        r1 = r0;
        w1 = w0;
        e1 = e0;
        struct timeval tv0 = { 0, 0 };
        int r = use_pselect ? real_pselect(nfds, &r1, &w1, &e1, &zero, sigmask)
                            : real_select(nfds, &r1, &w1, &e1, &tv0);
        if (r != 0) {
            if (r > 0) {
                if (rd)
                    *rd = r1;
                if (wr)
                    *wr = w1;
                if (ex)
                    *ex = e1;
            }
            return r;
        }
        int64_t now = vnow();
        if (now >= deadline) {
            if (rd)
                FD_ZERO(rd);
            if (wr)
                FD_ZERO(wr);
            if (ex)
                FD_ZERO(ex);
            return 0;
        }
        int64_t d = effective_deadline(deadline);
        if (d <= now)
            continue;
        r1 = r0;
        w1 = w0;
        e1 = e0;
        FD_SET(wake_fd, &r1);
        int top = nfds > wake_fd ? nfds : wake_fd + 1;
        bool watching = false;
        for (int fd = 0; fd < nfds && fd < MAX_TRACKED_FD; fd++)
            watching |= rd && FD_ISSET(fd, rd) && serial_fd[fd];
        __atomic_fetch_add(&page->waits, 1, __ATOMIC_RELAXED);
        block_begin(d, watching);
        r = use_pselect ? real_pselect(top, &r1, &w1, &e1, NULL, sigmask)
                        : real_select(top, &r1, &w1, &e1, NULL);
        int saved = errno;
        block_end();
        drain_wake();
        errno = saved;
        if (r < 0)
            return r;
        /* Loop back: the zero-timeout select at the top reports the user fds. */
    }
}

EXPORT int select(int nfds, fd_set *rd, fd_set *wr, fd_set *ex, struct timeval *tv)
{
    if (!page || (tv && tv->tv_sec == 0 && tv->tv_usec == 0)) {
        secondary_wait("select", !(tv && tv->tv_sec == 0 && tv->tv_usec == 0));
        return real_select(nfds, rd, wr, ex, tv);
    }
    int64_t deadline =
        tv ? vnow() + (int64_t)tv->tv_sec * NS + (int64_t)tv->tv_usec * 1000 : HT_NO_DEADLINE;
    int r = vselect(nfds, rd, wr, ex, deadline, NULL, false);
    if (tv) {
        /* Linux select() leaves the time not slept in *tv. */
        int64_t left = deadline - vnow();
        left = left > 0 ? left : 0;
        tv->tv_sec = left / NS;
        tv->tv_usec = (left % NS) / 1000;
    }
    return r;
}

EXPORT int pselect(int nfds, fd_set *rd, fd_set *wr, fd_set *ex, const struct timespec *tmo,
                   const sigset_t *sigmask)
{
    if (!page || (tmo && tmo->tv_sec == 0 && tmo->tv_nsec == 0)) {
        secondary_wait("pselect", !(tmo && tmo->tv_sec == 0 && tmo->tv_nsec == 0));
        return real_pselect(nfds, rd, wr, ex, tmo, sigmask);
    }
    return vselect(nfds, rd, wr, ex, deadline_after_ts(tmo), sigmask, true);
}

/* Put the wake FIFO into epoll set `epfd` once. */
static int epoll_add_wake(int epfd)
{
    pthread_mutex_lock(&lock);
    int free_slot = -1;
    for (int i = 0; i < MAX_EPOLLS; i++) {
        if (epolls_with_wake[i] == epfd) {
            pthread_mutex_unlock(&lock);
            return 0;
        }
        if (epolls_with_wake[i] < 0 && free_slot < 0)
            free_slot = i;
    }
    struct epoll_event ev = { .events = EPOLLIN, .data.u64 = WAKE_TAG };
    int r = real_epoll_ctl(epfd, EPOLL_CTL_ADD, wake_fd, &ev);
    if (r < 0 && errno == EEXIST)
        r = 0;
    if (r == 0 && free_slot >= 0)
        epolls_with_wake[free_slot] = epfd;
    pthread_mutex_unlock(&lock);
    if (r < 0)
        escape("epoll fd %d: cannot add the wake fd: %s", epfd, strerror(errno));
    return r;
}

static int drop_wake_events(struct epoll_event *ev, int n)
{
    int out = 0;
    for (int i = 0; i < n; i++)
        if (ev[i].data.u64 != WAKE_TAG)
            ev[out++] = ev[i];
    return out;
}

static int vepoll(int epfd, struct epoll_event *ev, int max, int64_t deadline,
                  const sigset_t *sigmask, bool use_pwait)
{
    if (epoll_add_wake(epfd) < 0)
        return use_pwait ? real_epoll_pwait(epfd, ev, max, -1, sigmask)
                         : real_epoll_wait(epfd, ev, max, -1);
    for (;;) {
        fire_timers();
        int r = use_pwait ? real_epoll_pwait(epfd, ev, max, 0, sigmask)
                          : real_epoll_wait(epfd, ev, max, 0);
        if (r < 0)
            return r;
        r = drop_wake_events(ev, r);
        if (r > 0)
            return r;
        drain_wake(); /* a leftover wake byte would make the set look ready forever */
        int64_t now = vnow();
        if (now >= deadline)
            return 0;
        int64_t d = effective_deadline(deadline);
        if (d <= now)
            continue;
        __atomic_fetch_add(&page->waits, 1, __ATOMIC_RELAXED);
        block_begin(d, epfd >= 0 && epfd < MAX_TRACKED_FD && epoll_watches_serial[epfd]);
        r = use_pwait ? real_epoll_pwait(epfd, ev, max, -1, sigmask)
                      : real_epoll_wait(epfd, ev, max, -1);
        int saved = errno;
        block_end();
        drain_wake();
        errno = saved;
        if (r < 0)
            return r;
        r = drop_wake_events(ev, r);
        if (r > 0)
            return r;
    }
}

EXPORT int epoll_wait(int epfd, struct epoll_event *ev, int max, int timeout)
{
    if (!page || timeout == 0) {
        secondary_wait("epoll_wait", timeout != 0);
        return real_epoll_wait(epfd, ev, max, timeout);
    }
    return vepoll(epfd, ev, max, deadline_after_ms(timeout), NULL, false);
}

EXPORT int epoll_pwait(int epfd, struct epoll_event *ev, int max, int timeout,
                       const sigset_t *sigmask)
{
    if (!page || timeout == 0) {
        secondary_wait("epoll_pwait", timeout != 0);
        return real_epoll_pwait(epfd, ev, max, timeout, sigmask);
    }
    return vepoll(epfd, ev, max, deadline_after_ms(timeout), sigmask, true);
}

/* Sleep until virtual `deadline`; timers and the runner's wake end each real wait. */
static int vsleep_until(int64_t deadline)
{
    for (;;) {
        fire_timers();
        int64_t now = vnow();
        if (now >= deadline)
            return 0;
        struct pollfd pf = { .fd = wake_fd, .events = POLLIN, .revents = 0 };
        __atomic_fetch_add(&page->waits, 1, __ATOMIC_RELAXED);
        block_begin(effective_deadline(deadline), false);
        int r = real_poll(&pf, 1, -1);
        int saved = errno;
        block_end();
        drain_wake();
        if (r < 0 && saved == EINTR) {
            errno = EINTR;
            return -1;
        }
    }
}

static void remaining(struct timespec *rem, int64_t deadline)
{
    if (rem) {
        int64_t left = deadline - vnow();
        *rem = to_ts(left > 0 ? left : 0);
    }
}

EXPORT int nanosleep(const struct timespec *req, struct timespec *rem)
{
    static int (*real)(const struct timespec *, struct timespec *);
    if (!page) {
        secondary_wait("nanosleep", true);
        if (!real)
            LOAD(real, "nanosleep");
        return real(req, rem);
    }
    if (!req || req->tv_nsec < 0 || req->tv_nsec >= NS || req->tv_sec < 0) {
        errno = EINVAL;
        return -1;
    }
    int64_t deadline = vnow() + from_ts(req);
    int r = vsleep_until(deadline);
    if (r < 0)
        remaining(rem, deadline);
    return r;
}

EXPORT int clock_nanosleep(clockid_t clk, int flags, const struct timespec *req,
                           struct timespec *rem)
{
    static int (*real)(clockid_t, int, const struct timespec *, struct timespec *);
    enum clock_kind k = page ? kind_of(clk) : CLK_REAL;
    if (k == CLK_REAL) {
        secondary_wait("clock_nanosleep", kind_of(clk) != CLK_REAL);
        if (!real)
            LOAD(real, "clock_nanosleep");
        return real(clk, flags, req, rem);
    }
    if (!req || req->tv_nsec < 0 || req->tv_nsec >= NS)
        return EINVAL;
    int64_t deadline =
        (flags & TIMER_ABSTIME) ? from_ts(req) - clock_at(k, 0) : vnow() + from_ts(req);
    if (vsleep_until(deadline) < 0) {
        if (!(flags & TIMER_ABSTIME))
            remaining(rem, deadline);
        return EINTR;
    }
    return 0;
}

EXPORT int usleep(useconds_t us)
{
    struct timespec ts = { .tv_sec = us / 1000000, .tv_nsec = (long)(us % 1000000) * 1000 };
    return nanosleep(&ts, NULL);
}

EXPORT unsigned int sleep(unsigned int s)
{
    struct timespec ts = { .tv_sec = s, .tv_nsec = 0 }, rem = { 0, 0 };
    if (nanosleep(&ts, &rem) < 0)
        return (unsigned int)rem.tv_sec + (rem.tv_nsec > 0);
    return 0;
}

/* ---- reads: blocking timerfd reads wait on virtual time; serial bytes are counted ---- */

static bool blocking(int fd)
{
    int fl = fcntl(fd, F_GETFL);
    return fl >= 0 && !(fl & O_NONBLOCK);
}

static void before_read(int fd)
{
    if (!page)
        return;
    pthread_mutex_lock(&lock);
    bool is_timer = fd >= 0 && timer_of(fd) != NULL;
    pthread_mutex_unlock(&lock);
    if (is_timer && blocking(fd)) {
        struct pollfd pf = { .fd = fd, .events = POLLIN, .revents = 0 };
        vpoll(&pf, 1, HT_NO_DEADLINE, NULL, false);
    }
}

static void after_read(int fd, ssize_t n)
{
    if (n > 0 && page && have_serial &&
        (fd < MAX_TRACKED_FD ? watched_serial(fd) : is_serial_dev(fd)))
        __atomic_fetch_add(&page->serial_rx, (uint64_t)n, __ATOMIC_SEQ_CST);
}

EXPORT ssize_t read(int fd, void *buf, size_t len)
{
    before_read(fd);
    ssize_t n = real_read(fd, buf, len);
    int saved = errno;
    after_read(fd, n);
    errno = saved;
    return n;
}

EXPORT ssize_t __read_chk(int fd, void *buf, size_t len, size_t buflen)
{
    before_read(fd);
    ssize_t n = real_read_chk(fd, buf, len, buflen);
    int saved = errno;
    after_read(fd, n);
    errno = saved;
    return n;
}

/* ---- receive timestamps: a packet arrives at the virtual now ----
 * (The DUT only runs at the instant its input arrived; a packet left queued while the
 * DUT waited on other fds gets the time it is read, not the time it came.) */

#ifndef SO_TIMESTAMP_NEW
#define SO_TIMESTAMP_NEW   63
#define SO_TIMESTAMPNS_NEW 64
#endif
#define SIOCGSTAMP_OLD_   0x8906
#define SIOCGSTAMPNS_OLD_ 0x8907
#define SIOCGSTAMP_NEW_   _IOR(0x89, 0x06, long long[2])
#define SIOCGSTAMPNS_NEW_ _IOR(0x89, 0x07, long long[2])

static void virtual_stamps(struct msghdr *msg)
{
    if (!page || !msg || !msg->msg_control || msg->msg_controllen < sizeof(struct cmsghdr))
        return;
    const int64_t ns = clock_at(CLK_WALL, vnow());
    for (struct cmsghdr *c = CMSG_FIRSTHDR(msg); c; c = CMSG_NXTHDR(msg, c)) {
        if (c->cmsg_level != SOL_SOCKET)
            continue;
        if (c->cmsg_type == SCM_TIMESTAMP && c->cmsg_len >= CMSG_LEN(sizeof(struct timeval))) {
            struct timeval tv = { .tv_sec = ns / NS, .tv_usec = (ns % NS) / 1000 };
            memcpy(CMSG_DATA(c), &tv, sizeof(tv));
        } else if (c->cmsg_type == SCM_TIMESTAMPNS &&
                   c->cmsg_len >= CMSG_LEN(sizeof(struct timespec))) {
            struct timespec ts = to_ts(ns);
            memcpy(CMSG_DATA(c), &ts, sizeof(ts));
        } else if ((c->cmsg_type == SO_TIMESTAMP_NEW || c->cmsg_type == SO_TIMESTAMPNS_NEW) &&
                   c->cmsg_len >= CMSG_LEN(2 * sizeof(long long))) {
            long long v[2] = { ns / NS,
                               c->cmsg_type == SO_TIMESTAMP_NEW ? (ns % NS) / 1000 : ns % NS };
            memcpy(CMSG_DATA(c), v, sizeof(v));
        }
    }
}

EXPORT ssize_t recvmsg(int fd, struct msghdr *msg, int flags)
{
    static ssize_t (*real)(int, struct msghdr *, int);
    if (!real)
        LOAD(real, "recvmsg");
    ssize_t n = real(fd, msg, flags);
    if (n >= 0)
        virtual_stamps(msg);
    return n;
}

EXPORT int recvmmsg(int fd, struct mmsghdr *vec, unsigned int vlen, int flags,
                    struct timespec *timeout)
{
    static int (*real)(int, struct mmsghdr *, unsigned int, int, struct timespec *);
    if (!real)
        LOAD(real, "recvmmsg");
    if (page && timeout)
        escape("recvmmsg() with a timeout runs on real time");
    int n = real(fd, vec, vlen, flags, timeout);
    for (int i = 0; i < n; i++)
        virtual_stamps(&vec[i].msg_hdr);
    return n;
}

EXPORT int ioctl(int fd, unsigned long req, ...)
{
    static int (*real)(int, unsigned long, ...);
    if (!real)
        LOAD(real, "ioctl");
    va_list ap;
    va_start(ap, req);
    void *arg = va_arg(ap, void *);
    va_end(ap);
    int r = real(fd, req, arg);
    if (r != 0 || !page || !arg)
        return r;
    const int64_t ns = clock_at(CLK_WALL, vnow());
    if (req == SIOCGSTAMP_OLD_) {
        struct timeval tv = { .tv_sec = ns / NS, .tv_usec = (ns % NS) / 1000 };
        memcpy(arg, &tv, sizeof(tv));
    } else if (req == SIOCGSTAMPNS_OLD_) {
        struct timespec ts = to_ts(ns);
        memcpy(arg, &ts, sizeof(ts));
    } else if (req == SIOCGSTAMP_NEW_ || req == SIOCGSTAMPNS_NEW_) {
        long long v[2] = { ns / NS, req == SIOCGSTAMP_NEW_ ? (ns % NS) / 1000 : ns % NS };
        memcpy(arg, v, sizeof(v));
    }
    return r;
}

EXPORT int close(int fd)
{
    if (page && (fd == wake_fd || fd == notify_fd)) {
        /* A program closing fds it does not know would cut the runner off. */
        escape("the program closed the lockstep wake fd %d", fd);
        errno = EBADF;
        return -1;
    }
    pthread_mutex_lock(&lock);
    struct vtimer *t = fd >= 0 ? timer_of(fd) : NULL;
    if (t)
        t->fd = -1;
    for (int i = 0; i < MAX_EPOLLS; i++)
        if (epolls_with_wake[i] == fd)
            epolls_with_wake[i] = -1;
    pthread_mutex_unlock(&lock);
    if (fd >= 0 && fd < MAX_TRACKED_FD) {
        serial_fd[fd] = false;
        epoll_watches_serial[fd] = false;
    }
    return real_close(fd);
}
