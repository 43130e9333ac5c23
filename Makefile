# One build entry for every C part; `make` builds them all.
# The two README commands are `make run` and `make test`.

PYTHON ?= python3
PACKAGE := src/hilbench
DATA := $(PACKAGE)/data
SUBDIRS := fmu $(PACKAGE)/vcan $(PACKAGE)/lockstep $(PACKAGE)/world firmware_stub tests/vcan

.PHONY: all setup run test test-guest lint format docs clean package-native simavr-data $(SUBDIRS)

all: $(SUBDIRS) package-native simavr-data

# The ring board's AVR image and its simavr runner (`--ultrasonic simavr`), when the AVR
# toolchain and libsimavr-dev were there to build them (not in the wheel).
RING_BUILD := firmware_stub/arduino/build
simavr-data: firmware_stub
	@if [ -x $(RING_BUILD)/simavr/ring_simavr ] && [ -f $(RING_BUILD)/avr/ultrasonic_ring.elf ]; then \
		install -D -m 0755 $(RING_BUILD)/simavr/ring_simavr $(DATA)/bin/ring_simavr; \
		install -D -m 0644 $(RING_BUILD)/avr/ultrasonic_ring.elf $(DATA)/avr/ultrasonic_ring.elf; \
	fi

$(SUBDIRS):
	$(MAKE) -C $@ PYTHON=$(PYTHON)

# What the package itself ships (the wheel's build hook calls this): the
# libraries it loads, and the FMU and reference controller copied into
# $(DATA), where hilbench.resources finds them. No AVR or fuzz builds.
package-native:
	$(MAKE) -C $(PACKAGE)/vcan PYTHON=$(PYTHON)
	$(MAKE) -C $(PACKAGE)/lockstep PYTHON=$(PYTHON)
	$(MAKE) -C $(PACKAGE)/world PYTHON=$(PYTHON)
	$(MAKE) -C fmu build/wheelchair.fmu PYTHON=$(PYTHON)
	$(MAKE) -C firmware_stub build/wheelchair-assist PYTHON=$(PYTHON)
	install -D -m 0644 fmu/build/wheelchair.fmu $(DATA)/wheelchair.fmu
	install -D -m 0755 firmware_stub/build/wheelchair-assist $(DATA)/bin/wheelchair-assist

# Installs system packages (if missing) and the Python package, then builds.
setup:
	./scripts/setup.sh

run: setup
	$(PYTHON) -m hilbench run safety --out out/safety --repeat-degraded 2

test: setup
	$(PYTHON) -m ruff check .
	$(PYTHON) -m pytest

# The kernel_can cases alone: on a kernel with CAN natively, elsewhere in one
# guest kernel boot (tests/guest_plugin.py).
test-guest: setup
	$(PYTHON) -m pytest -m kernel_can

lint:
	$(PYTHON) -m ruff check .

# One C style for every C part (.clang-format; tests/test_c_style.py checks it).
CLANG_FORMAT ?= $(shell command -v clang-format-14 || command -v clang-format)
format:
	git ls-files '*.c' '*.h' | xargs $(CLANG_FORMAT) -i --style=file

# The generated sections of docs/ (CAN matrix, scenario, fault and campaign references),
# from the DBC and the loaders' schema tables; tests/test_docs.py fails while they are stale.
docs:
	$(PYTHON) scripts/gen_reference_docs.py

clean:
	for d in $(SUBDIRS); do $(MAKE) -C $$d clean; done
	rm -rf $(DATA)
