/* hostile-can-flood: a babbling controller. Sends 8-byte frames on id 0x000
 * (it wins every arbitration) as fast as the socket takes them, for the whole
 * run, while a second socket (filtered to the bench's JOYSTICK_DEMAND and
 * ODOMETRY) counts what the bench still gets through; the counts go to stderr
 * at SIGTERM. The bench's own frames must still flow and the verdict must
 * name the babble. */
#include "hostile.h"

#include <signal.h>

static volatile sig_atomic_t stop;

static void on_term(int sig)
{
    (void)sig;
    stop = 1;
}

int main(int argc, char **argv)
{
    const struct hostile_args a = hostile_parse(argc, argv);
    const int tx = hostile_can(a.can, 0);
    const int rx = hostile_can(a.can, 0);
    const struct can_filter bench[] = { { 0x101, CAN_SFF_MASK }, { 0x111, CAN_SFF_MASK } };
    if (setsockopt(rx, SOL_CAN_RAW, CAN_RAW_FILTER, bench, sizeof bench) != 0) {
        perror("setsockopt(CAN_RAW_FILTER)");
        return 1;
    }
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_term;
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    struct can_frame f, in;
    memset(&f, 0, sizeof f);
    f.can_id = 0x000;
    f.can_dlc = 8;
    unsigned long sent = 0, refused = 0, joystick = 0, odometry = 0;
    while (!stop) {
        memcpy(f.data, &sent, sizeof sent < 8 ? sizeof sent : 8);
        if (write(tx, &f, sizeof f) == (ssize_t)sizeof f) {
            sent++;
        } else if (errno == ENOBUFS || errno == EAGAIN) {
            refused++; /* the queue is full: a babbler tries again at once */
        } else if (errno != EINTR) {
            perror("write(CAN)");
            return 1;
        }
        if (sent % 64 == 0) {
            while (recv(rx, &in, sizeof in, MSG_DONTWAIT) == (ssize_t)sizeof in) {
                joystick += in.can_id == 0x101;
                odometry += in.can_id == 0x111;
            }
        }
    }
    fprintf(stderr,
            "hostile-can-flood: sent %lu frames (%lu refused); heard JOYSTICK_DEMAND "
            "%lu ODOMETRY %lu\n",
            sent, refused, joystick, odometry);
    return 0;
}
