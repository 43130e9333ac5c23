/* hostile-serial-garbage: writes random bytes into its serial port (towards
 * the ultrasonic board, which ignores what it receives) as fast as the port
 * takes them, and never drives the chair. */
#include "hostile.h"

#include <fcntl.h>

int main(int argc, char **argv)
{
    const struct hostile_args a = hostile_parse(argc, argv);
    const int fd = open(a.ultrasonic, O_RDWR | O_NOCTTY);
    if (fd < 0) {
        perror(a.ultrasonic);
        return 1;
    }
    unsigned char junk[4096];
    unsigned int x = 12345;
    for (;;) {
        for (size_t i = 0; i < sizeof junk; i++) {
            x = x * 1103515245u + 12345u;
            junk[i] = (unsigned char)(x >> 16);
        }
        if (write(fd, junk, sizeof junk) < 0 && errno != EAGAIN && errno != EINTR) {
            perror("write(serial)");
            hostile_sleep_ms(10);
        }
    }
}
