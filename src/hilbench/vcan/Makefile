# Userspace SocketCAN: the hub and the LD_PRELOAD library, built into build/.
# Self-contained: setup.py runs `make -C src/hilbench/vcan` when the package installs.

CC ?= cc
CFLAGS ?= -O2 -g
WARN := -std=gnu11 -Wall -Wextra -Wpedantic -Werror
BUILD := build

HUB := $(BUILD)/hilvcan-hub
LIB := $(BUILD)/libhilvcan.so
INPROC := $(BUILD)/libhilvcanhub.so
PERF := $(BUILD)/hilvcan-perf

.PHONY: all clean

all: $(HUB) $(LIB) $(INPROC) $(PERF)

$(BUILD):
	mkdir -p $@

$(HUB): hub.c bcm.c hub.h hilvcan_proto.h | $(BUILD)
	$(CC) $(WARN) $(CFLAGS) -o $@ hub.c bcm.c

# The same hub as a library a lockstep runner turns in its own process (hub.c, HV_INPROC).
$(INPROC): hub.c bcm.c hub.h hilvcan_proto.h | $(BUILD)
	$(CC) $(WARN) $(CFLAGS) -DHV_INPROC -fPIC -shared -fvisibility=hidden -o $@ hub.c bcm.c

# Benchmark probe: plain SocketCAN, no hilvcan headers.
$(PERF): perf.c | $(BUILD)
	$(CC) $(WARN) $(CFLAGS) -o $@ perf.c

# -fvisibility=hidden: only the wrapped libc symbols are exported.
$(LIB): preload.c hilvcan_proto.h | $(BUILD)
	$(CC) $(WARN) $(CFLAGS) -fPIC -shared -fvisibility=hidden -o $@ preload.c -ldl -lpthread

clean:
	rm -rf $(BUILD)
