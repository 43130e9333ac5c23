# The C SocketCAN semantics probe the vcan tests run on both backends, built
# into build/ (make all builds it too: a guest kernel run finds it built, since
# the guest sees this checkout read-only).

CC ?= cc
WARN := -std=gnu11 -Wall -Wextra -Wpedantic -Werror
BUILD := build

.PHONY: all clean

all: $(BUILD)/can_semantics

$(BUILD)/can_semantics: can_semantics.c
	mkdir -p $(BUILD)
	$(CC) $(WARN) -O1 -o $@ $<

clean:
	rm -rf $(BUILD)
