/* wheelchair-assist: the reference DUT (DESIGN 4.3, 7). */
#include "runtime.h"

int main(int argc, char **argv)
{
    return runtime_main(argc, argv, CONTROLLER_MODE_ASSIST);
}
