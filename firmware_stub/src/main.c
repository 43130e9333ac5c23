/* wheelchair-assist: the reference DUT (docs/contracts/dut-launch.md,
 * docs/design.md#reference-controller). */
#include "runtime.h"

int main(int argc, char **argv)
{
    return runtime_main(argc, argv, CONTROLLER_MODE_ASSIST);
}
