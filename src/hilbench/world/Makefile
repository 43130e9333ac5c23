# The world kernels (build/libworldkernel.so): clearance screen and sonar scan, loaded
# by kernel.py with ctypes. Built by the top-level Makefile and setup.py.
# -ffp-contract=off: no fused multiply-adds, so the results equal the numpy reference's.

CC ?= cc
CFLAGS ?= -O2 -g
WARN := -std=c11 -Wall -Wextra -Wpedantic -Werror
BUILD := build
LIB := $(BUILD)/libworldkernel.so

.PHONY: all clean

all: $(LIB)

$(BUILD):
	mkdir -p $@

$(LIB): worldkernel.c worldkernel.h | $(BUILD)
	$(CC) $(WARN) $(CFLAGS) -ffp-contract=off -fPIC -shared -o $@ worldkernel.c -lm

clean:
	rm -rf $(BUILD)
