/* hostile-every-frame: sends a frame with every standard id and every DLC
 * (0..8, data and remote frames), extended ids across the 29-bit range, and
 * CAN FD frames of every FD length (with and without bit-rate switch) on
 * every id the bench knows -- the ids the bench decodes get every wrong length.
 * Then it runs as the reference controller. The bench must decode or skip
 * every one without harm. It starts once it hears the bench's first
 * JOYSTICK_DEMAND, so the bench is listening. */
#include "hostile.h"
#include "runtime.h"

static const int fd_lengths[] = { 0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64 };
static const canid_t known[] = { 0x101, 0x111, 0x201, 0x301 };

static unsigned long sent, refused;

static void send_frame(int s, const void *frame, size_t size)
{
    for (int tries = 0; tries < 50; tries++) {
        if (write(s, frame, size) == (ssize_t)size) {
            if (++sent % 256 == 0) {
                hostile_sleep_ms(1); /* keep within what the bus carries */
            }
            return;
        }
        if (errno != ENOBUFS && errno != EAGAIN) {
            break;
        }
        hostile_sleep_ms(1);
    }
    refused++;
}

int main(int argc, char **argv)
{
    const struct hostile_args a = hostile_parse(argc, argv);
    const int s = hostile_can(a.can, 1);
    struct canfd_frame first;
    for (int waited = 0; waited < 10000; waited++) {
        if (recv(s, &first, sizeof first, MSG_DONTWAIT) > 0 && first.can_id == 0x101) {
            break;
        }
        hostile_sleep_ms(1);
    }
    struct can_frame f;
    for (canid_t id = 0; id <= CAN_SFF_MASK; id++) {
        for (int dlc = 0; dlc <= 8; dlc++) {
            memset(&f, 0, sizeof f);
            f.can_id = id;
            f.can_dlc = (__u8)dlc;
            memset(f.data, 0xA5 ^ (int)id, (size_t)dlc);
            send_frame(s, &f, sizeof f);
        }
        f.can_id = id | CAN_RTR_FLAG;
        f.can_dlc = (__u8)(id % 9);
        send_frame(s, &f, sizeof f);
    }
    for (canid_t id = 0; id <= CAN_EFF_MASK; id += 0x1FFFF) {
        memset(&f, 0, sizeof f);
        f.can_id = id | CAN_EFF_FLAG;
        f.can_dlc = 8;
        send_frame(s, &f, sizeof f);
    }
    struct canfd_frame fd;
    unsigned long fd_sent = 0;
    for (size_t k = 0; k < sizeof known / sizeof known[0]; k++) {
        for (size_t i = 0; i < sizeof fd_lengths / sizeof fd_lengths[0]; i++) {
            for (int brs = 0; brs <= 1; brs++) {
                memset(&fd, 0, sizeof fd);
                fd.can_id = known[k];
                fd.len = (__u8)fd_lengths[i];
                fd.flags = (__u8)(brs ? CANFD_BRS : 0);
                memset(fd.data, 0x5A, fd.len);
                const unsigned long before = sent;
                send_frame(s, &fd, sizeof fd);
                fd_sent += sent - before;
            }
        }
    }
    fprintf(stderr, "hostile-every-frame: %lu frames sent (%lu FD), %lu refused\n", sent, fd_sent,
            refused);
    close(s);
    return runtime_main(argc, argv, CONTROLLER_MODE_ASSIST);
}
