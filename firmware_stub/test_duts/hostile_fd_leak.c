/* hostile-fd-leak: opens /dev/null until refused (a descriptor leak), gives
 * back eight so it can still open its devices, then runs as the reference
 * controller. The verdict must name the open-files limit. */
#include "hostile.h"
#include "runtime.h"

#include <fcntl.h>

int main(int argc, char **argv)
{
    int last = -1, count = 0;
    for (;;) {
        const int fd = open("/dev/null", O_RDONLY);
        if (fd < 0) {
            break;
        }
        last = fd;
        count++;
    }
    fprintf(stderr, "hostile-fd-leak: %d descriptors opened, then %s\n", count, strerror(errno));
    for (int i = 0; i < 8 && last >= 0; i++) {
        close(last--);
    }
    return runtime_main(argc, argv, CONTROLLER_MODE_ASSIST);
}
