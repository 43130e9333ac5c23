/* hostile-pty-settings: keeps changing its serial port's settings under the
 * bench -- canonical mode with echo (every byte the board sends comes back),
 * software flow control (an XOFF byte in the stream stops the line), 7 data
 * bits with parity, a 50 baud line, a stopped output -- and reads nothing. */
#include "hostile.h"

#include <fcntl.h>
#include <termios.h>

int main(int argc, char **argv)
{
    const struct hostile_args a = hostile_parse(argc, argv);
    const int fd = open(a.ultrasonic, O_RDWR | O_NOCTTY);
    if (fd < 0) {
        perror(a.ultrasonic);
        return 1;
    }
    struct termios t;
    for (unsigned int round = 0;; round++) {
        if (tcgetattr(fd, &t) != 0) {
            perror("tcgetattr");
            return 1;
        }
        t.c_lflag |= ICANON | ECHO | ECHOE | ECHOK | ECHOCTL | IEXTEN | ISIG;
        t.c_iflag |= IXON | IXOFF | ICRNL | ISTRIP;
        t.c_oflag |= OPOST | ONLCR;
        t.c_cflag = (t.c_cflag & ~(tcflag_t)CSIZE) | CS7 | PARENB;
        cfsetspeed(&t, round % 2 ? B50 : B300);
        tcsetattr(fd, round % 3 ? TCSANOW : TCSAFLUSH, &t);
        tcflow(fd, round % 2 ? TCOOFF : TCOON);
        hostile_sleep_ms(100);
    }
}
