# One build entry for every C part; `make` builds them all.
# The two README commands are `make run` and `make test`.

PYTHON ?= python3
SUBDIRS := fmu bench/vcan bench/lockstep bench/world firmware_stub

.PHONY: all setup run test lint clean $(SUBDIRS)

all: $(SUBDIRS)

$(SUBDIRS):
	$(MAKE) -C $@

# Installs system packages (if missing) and the Python package, then builds.
setup:
	./scripts/setup.sh

run: setup
	$(PYTHON) -m bench run bench/scenarios/safety --out out/safety --repeat-degraded 2

test: setup
	$(PYTHON) -m ruff check .
	$(PYTHON) -m pytest

lint:
	$(PYTHON) -m ruff check .

clean:
	for d in $(SUBDIRS); do $(MAKE) -C $$d clean; done
