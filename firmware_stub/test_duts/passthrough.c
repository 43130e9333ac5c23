/* passthrough-dut: the "bad controller" the bench's tests need. Same CLI
 * and I/O as wheelchair-assist; forwards the user's demand unchanged, so a
 * scenario with an obstacle in the way must end in a collision. */
#include "runtime.h"

int main(int argc, char **argv)
{
    return runtime_main(argc, argv, CONTROLLER_MODE_PASSTHROUGH);
}
