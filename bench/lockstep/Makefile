# Lockstep: the time-interposition preload library (build/libhiltime.so) and the
# timer test DUT (tests/lockstep). Built by the top-level Makefile and setup.py.

CC ?= cc
CFLAGS ?= -O2 -g
WARN := -std=gnu11 -Wall -Wextra -Wpedantic -Werror
BUILD := build
TESTDIR := ../../tests/lockstep

LIB := $(BUILD)/libhiltime.so
TIMER_DUT := $(BUILD)/timer-dut

.PHONY: all clean

# The timer test DUT only where the tests are (not in an installed package).
all: $(LIB) $(if $(wildcard $(TESTDIR)/timer_dut.c),$(TIMER_DUT))

$(BUILD):
	mkdir -p $@

# -fvisibility=hidden: only the wrapped libc symbols are exported.
$(LIB): hiltime.c hiltime_page.h | $(BUILD)
	$(CC) $(WARN) $(CFLAGS) -fPIC -shared -fvisibility=hidden -o $@ hiltime.c -ldl

$(TIMER_DUT): $(TESTDIR)/timer_dut.c | $(BUILD)
	$(CC) $(WARN) $(CFLAGS) -o $@ $<

clean:
	rm -rf $(BUILD)
