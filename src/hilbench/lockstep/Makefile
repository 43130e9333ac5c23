# Lockstep: the time-interposition preload library (build/libhiltime.so) and the
# timer test DUT (tests/lockstep). Built by the top-level Makefile and setup.py.

CC ?= cc
CFLAGS ?= -O2 -g
WARN := -std=gnu11 -Wall -Wextra -Wpedantic -Werror
BUILD := build
TESTDIR := ../../../tests/lockstep

LIB := $(BUILD)/libhiltime.so
TIMER_DUT := $(BUILD)/timer-dut
# The same program linked statically: the preload cannot reach it (the refusal test).
TIMER_DUT_STATIC := $(BUILD)/timer-dut-static

.PHONY: all clean

# The timer test DUT only where the tests are (not in an installed package).
all: $(LIB) $(if $(wildcard $(TESTDIR)/timer_dut.c),$(TIMER_DUT) $(TIMER_DUT_STATIC))

$(BUILD):
	mkdir -p $@

# -fvisibility=hidden: only the wrapped libc symbols are exported.
$(LIB): hiltime.c hiltime_page.h | $(BUILD)
	$(CC) $(WARN) $(CFLAGS) -fPIC -shared -fvisibility=hidden -o $@ hiltime.c -ldl

$(TIMER_DUT): $(TESTDIR)/timer_dut.c | $(BUILD)
	$(CC) $(WARN) $(CFLAGS) -o $@ $<

$(TIMER_DUT_STATIC): $(TESTDIR)/timer_dut.c | $(BUILD)
	$(CC) $(WARN) $(CFLAGS) -static -o $@ $<

clean:
	rm -rf $(BUILD)
