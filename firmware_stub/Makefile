# Reference DUT firmware: `make` builds build/wheelchair-assist and the test
# DUTs; `make check` runs the C tests; `make fuzz` runs a short libFuzzer
# campaign; `make avr` builds the control logic for an ATmega2560 and
# prints its flash/RAM use. Generated code lives in build/gen only.

PYTHON ?= python3
CC ?= cc
CLANG ?= clang
AVR_CC ?= avr-gcc
AVR_SIZE ?= avr-size
FUZZ_SECONDS ?= 15

BUILD := build
GEN := $(BUILD)/gen
OBJ := $(BUILD)/obj
DBC := ../src/hilbench/protocol/wheelchair.dbc
CORPUS := ../tests/firmware/corpus
CTESTS := ../tests/firmware

WARN := -std=c11 -Wall -Wextra -Wpedantic -Werror
OPT ?= -O2 -g
# mavgen's headers are third-party generated code that trips -Wpedantic
# (enum values beyond int, packed-member addresses); -isystem keeps our
# warnings strict and theirs quiet.
INCLUDES := -Isrc -I$(GEN) -isystem $(GEN)/mavlink
CFLAGS_ALL := $(WARN) $(OPT) $(INCLUDES) $(CFLAGS)

MAVLINK_XML := $(shell $(PYTHON) -c 'import os, pymavlink; print(os.path.join(os.path.dirname(pymavlink.__file__), "dialects", "v20", "common.xml"))')
MAVLINK_STAMP := $(GEN)/mavlink/common/mavlink.h
CANTOOLS_C := $(GEN)/wheelchair.c
CANTOOLS_H := $(GEN)/wheelchair.h
GENERATED := $(MAVLINK_STAMP) $(CANTOOLS_H)

# The control core proper (Algorithms 1 and 2, supervisor, sensor table).
CORE_SRC := src/assist.c src/supervisor.c src/sensor_table.c src/crc8.c
# The whole DUT logic without I/O: core + CAN codec + MAVLink parser.
LOGIC_SRC := $(CORE_SRC) src/can_codec.c src/sensor_rx.c src/controller.c
LINUX_SRC := src/cli.c src/runtime.c
HEADERS := $(wildcard src/*.h)

LOGIC_OBJ := $(patsubst src/%.c,$(OBJ)/%.o,$(LOGIC_SRC)) $(OBJ)/wheelchair.o
LINUX_OBJ := $(patsubst src/%.c,$(OBJ)/%.o,$(LINUX_SRC))

.PHONY: all gen check fuzz avr clean clean-avr

# Hostile test DUTs (test_duts/README.md): each misbehaves in one way the bench must survive.
HOSTILE := forkbomb alloc fd_leak can_flood every_frame serial_garbage pty_settings \
	ignore_signals
HOSTILE_BIN := $(patsubst %,$(BUILD)/hostile-%,$(subst _,-,$(HOSTILE)))

all: $(BUILD)/wheelchair-assist $(BUILD)/passthrough-dut $(HOSTILE_BIN)
	@if [ -f arduino/Makefile ]; then $(MAKE) -C arduino; fi

gen: $(GENERATED)

$(CANTOOLS_C) $(CANTOOLS_H): $(DBC)
	@mkdir -p $(GEN)
	$(PYTHON) -m cantools generate_c_source $(DBC) -o $(GEN)

$(MAVLINK_STAMP): $(MAVLINK_XML)
	@mkdir -p $(GEN)/mavlink
	$(PYTHON) -m pymavlink.tools.mavgen --lang=C --wire-protocol=2.0 -o $(GEN)/mavlink $(MAVLINK_XML) >/dev/null
	@touch $@

$(OBJ)/%.o: src/%.c $(HEADERS) $(GENERATED)
	@mkdir -p $(OBJ)
	$(CC) $(CFLAGS_ALL) -c $< -o $@

$(OBJ)/wheelchair.o: $(CANTOOLS_C) $(CANTOOLS_H)
	@mkdir -p $(OBJ)
	$(CC) $(CFLAGS_ALL) -c $< -o $@

$(OBJ)/main.o $(OBJ)/passthrough.o: $(HEADERS) $(GENERATED)
$(OBJ)/passthrough.o: test_duts/passthrough.c
	@mkdir -p $(OBJ)
	$(CC) $(CFLAGS_ALL) -c $< -o $@

$(BUILD)/wheelchair-assist: $(OBJ)/main.o $(LINUX_OBJ) $(LOGIC_OBJ)
	$(CC) $(OPT) $^ -lm -o $@

$(BUILD)/passthrough-dut: $(OBJ)/passthrough.o $(LINUX_OBJ) $(LOGIC_OBJ)
	$(CC) $(OPT) $^ -lm -o $@

# Linked with the runtime, so those that end up behaving as the reference controller can.
.SECONDEXPANSION:
$(BUILD)/hostile-%: test_duts/hostile_$$(subst -,_,$$*).c test_duts/hostile.h $(LINUX_OBJ) \
		$(LOGIC_OBJ) $(HEADERS) $(GENERATED)
	$(CC) $(CFLAGS_ALL) $< $(LINUX_OBJ) $(LOGIC_OBJ) -lm -o $@

# C unit tests of the control core and the controller.
$(BUILD)/test_firmware: $(CTESTS)/test_firmware.c $(LOGIC_OBJ) $(HEADERS)
	$(CC) $(CFLAGS_ALL) $(CTESTS)/test_firmware.c $(LOGIC_OBJ) -lm -o $@

check: $(BUILD)/test_firmware
	./$(BUILD)/test_firmware

# libFuzzer harnesses, built with ASan+UBSan from the same sources.
FUZZ_FLAGS := $(WARN) -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined $(INCLUDES)
FUZZ_TARGETS := fuzz_mavlink fuzz_can fuzz_controller

$(BUILD)/fuzz/%: fuzz/%.c fuzz/fuzz_common.h $(LOGIC_SRC) $(CANTOOLS_C) $(HEADERS) $(GENERATED)
	@mkdir -p $(BUILD)/fuzz
	$(CLANG) $(FUZZ_FLAGS) $< $(LOGIC_SRC) $(CANTOOLS_C) -lm -o $@

# New inputs go to build/fuzz/corpus-*; the kept seed corpus is read-only.
fuzz: $(addprefix $(BUILD)/fuzz/,$(FUZZ_TARGETS))
	@for t in $(FUZZ_TARGETS); do \
	  seeds=$(CORPUS)/$${t#fuzz_}; work=$(BUILD)/fuzz/corpus-$${t#fuzz_}; \
	  mkdir -p $$work; \
	  echo "fuzz: $$t for $(FUZZ_SECONDS) s (seeds $$seeds)"; \
	  ./$(BUILD)/fuzz/$$t -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 \
	    -artifact_prefix=$(BUILD)/fuzz/$$t- $$work $$seeds 2>$(BUILD)/fuzz/$$t.log \
	    || { tail -n 40 $(BUILD)/fuzz/$$t.log; exit 1; }; \
	  grep -E '^stat::(number_of_executed_units|average_exec_per_sec|new_units_added)' $(BUILD)/fuzz/$$t.log; \
	  grep -E 'cov: [0-9]+' $(BUILD)/fuzz/$$t.log | tail -n 1; \
	done

# ATmega2560 build of the controller logic (core + codecs + MAVLink
# parser) with a bare main that feeds it from volatile registers, so the
# linker keeps everything a real board would run.
AVR_FLAGS := -std=c11 -Wall -Wextra -Wpedantic -Werror -Os -mmcu=atmega2560 -ffunction-sections -fdata-sections $(INCLUDES)
AVR_CORE_ELF := $(BUILD)/avr/core.elf
AVR_LOGIC_ELF := $(BUILD)/avr/controller.elf

$(AVR_CORE_ELF): avr/core_main.c $(CORE_SRC) $(HEADERS)
	@mkdir -p $(BUILD)/avr
	$(AVR_CC) $(AVR_FLAGS) -Wl,--gc-sections avr/core_main.c $(CORE_SRC) -lm -o $@

# mavgen's CRC-extra table covers all of common.xml (~2 KiB) and avr-gcc
# keeps it in SRAM; the board only needs HEARTBEAT and DISTANCE_SENSOR, so
# their entries are copied out of the generated header at build time.
AVR_MAVLINK_CRCS := $(GEN)/avr_mavlink_crcs.h
$(AVR_MAVLINK_CRCS): $(MAVLINK_STAMP) avr/extract_crcs.py
	$(PYTHON) avr/extract_crcs.py $(GEN)/mavlink/common/common.h 0 132 > $@

$(AVR_LOGIC_ELF): avr/controller_main.c $(LOGIC_SRC) $(CANTOOLS_C) $(HEADERS) $(GENERATED) $(AVR_MAVLINK_CRCS)
	@mkdir -p $(BUILD)/avr
	$(AVR_CC) $(AVR_FLAGS) -include $(AVR_MAVLINK_CRCS) -Wl,--gc-sections avr/controller_main.c $(LOGIC_SRC) $(CANTOOLS_C) -lm -o $@

avr: $(AVR_CORE_ELF) $(AVR_LOGIC_ELF)
	@echo "avr: control core (Algorithms 1+2, f, supervisor, sensor table) on ATmega2560:"
	@$(AVR_SIZE) --format=avr --mcu=atmega2560 $(AVR_CORE_ELF) | grep -E 'Program|Data'
	@echo "avr: whole controller logic (core + CAN codec + MAVLink parser) on ATmega2560:"
	@$(AVR_SIZE) --format=avr --mcu=atmega2560 $(AVR_LOGIC_ELF) | grep -E 'Program|Data'

clean:
	rm -rf $(BUILD)
	@if [ -f arduino/Makefile ]; then $(MAKE) -C arduino clean; fi

clean-avr:
	rm -rf $(BUILD)/avr
