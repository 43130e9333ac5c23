#!/bin/sh
# A controller that closes its standard output and error, then runs the
# reference controller: whatever it opens next (its CAN socket, its serial
# port) takes descriptors 1 and 2, so its log lines go there.
exec >&- 2>&-
exec "$(dirname "$0")/../build/wheelchair-assist" "$@"
