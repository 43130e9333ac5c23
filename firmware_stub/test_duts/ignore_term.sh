#!/bin/sh
# A controller wrapper that ignores SIGTERM and starts a child that ignores it too.
trap "" TERM
(trap "" TERM; exec sleep 777) &
exec sleep 778
