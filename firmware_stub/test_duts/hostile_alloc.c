/* hostile-alloc: allocates (and touches) memory 1 MiB at a time until refused
 * or 64 GiB, never freeing it, then runs as the reference controller. Under an
 * address-space limit the allocations are refused; under the bench's memory
 * limit the whole DUT is killed. Either way the verdict must name the limit. */
#include "hostile.h"
#include "runtime.h"

#define CHUNK (1L << 20)
#define MOST  (64L << 10) /* chunks: 64 GiB */

int main(int argc, char **argv)
{
    long got = 0;
    for (; got < MOST; got++) {
        char *p = malloc(CHUNK);
        if (p == NULL) {
            break;
        }
        memset(p, (int)(got & 0xff) | 1, CHUNK);
        if (got % 8 == 7) {
            hostile_sleep_ms(10); /* a leak, not a memset benchmark: ~800 MiB/s */
        }
    }
    fprintf(stderr, "hostile-alloc: %ld MiB allocated, then %s\n", got,
            got < MOST ? "refused" : "stopped");
    return runtime_main(argc, argv, CONTROLLER_MODE_ASSIST);
}
