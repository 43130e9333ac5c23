/* hostile-ignore-signals: ignores every signal it can, starts a child that
 * leaves its session (setsid) and a grandchild whose parent exits (an orphan),
 * both ignoring signals too, and never drives the chair. Only SIGKILL ends
 * them; none may outlive the run. */
#include "hostile.h"

#include <signal.h>

static void ignore_all(void)
{
    for (int sig = 1; sig < NSIG; sig++) {
        if (sig != SIGKILL && sig != SIGSTOP && sig != SIGCHLD) {
            signal(sig, SIG_IGN);
        }
    }
}

int main(void)
{
    ignore_all();
    if (fork() == 0) {
        setsid();
        if (fork() == 0) {
            if (fork() == 0) {
                for (;;) {
                    pause();
                }
            }
            _exit(0); /* leaves its child an orphan */
        }
        for (;;) {
            pause();
        }
    }
    for (;;) {
        pause();
    }
}
