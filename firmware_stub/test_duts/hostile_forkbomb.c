/* hostile-forkbomb: tries to start 10,000 children (each waits forever), then
 * runs as the reference controller. The bench's process limit must refuse the
 * excess, the verdict must name it, and every child must be gone after the run. */
#include "hostile.h"
#include "runtime.h"

#include <signal.h>

#define CHILDREN 10000

int main(int argc, char **argv)
{
    int started = 0, refused = 0;
    for (int i = 0; i < CHILDREN; i++) {
        const pid_t pid = fork();
        if (pid == 0) {
            for (;;) {
                pause();
            }
        }
        if (pid < 0) {
            refused++;
        } else {
            started++;
        }
    }
    fprintf(stderr, "hostile-forkbomb: %d children started, %d forks refused\n", started, refused);
    return runtime_main(argc, argv, CONTROLLER_MODE_ASSIST);
}
