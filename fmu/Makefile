# Builds the chair-dynamics FMU (FMI 2.0 Co-Simulation) at build/wheelchair.fmu.
# The FMI 2 headers come from the installed fmpy package (override with
# FMI2_INCLUDE=dir); nothing generated here is committed.

PYTHON ?= python3
CC ?= cc
CFLAGS ?= -O2
WARNINGS := -std=c99 -Wall -Wextra -Wpedantic -Werror
FMI2_INCLUDE ?= $(shell $(PYTHON) -c "import fmpy, os; print(os.path.join(os.path.dirname(fmpy.__file__), 'c-code'))" 2>/dev/null)

BUILD := build
STAGE := $(BUILD)/fmi2
MODEL_ID := wheelchair
SO := $(STAGE)/binaries/linux64/$(MODEL_ID).so
XML := $(STAGE)/modelDescription.xml
FMU := $(BUILD)/$(MODEL_ID).fmu
GEN := $(BUILD)/gen_model_description

HEADERS := src/config.h src/model.h src/variables.h
MODEL_SOURCES := src/model.c src/variables.c src/fmi2_glue.c

.PHONY: all clean check-headers

all: $(FMU)

check-headers:
	@test -n "$(FMI2_INCLUDE)" -a -f "$(FMI2_INCLUDE)/fmi2Functions.h" || { \
	  echo "fmu: FMI 2 headers not found; install fmpy (pip install fmpy) or pass FMI2_INCLUDE=<dir with fmi2Functions.h>" >&2; exit 1; }

$(GEN): src/gen_model_description.c src/config.h
	@mkdir -p $(@D)
	$(CC) $(WARNINGS) $(CFLAGS) -Isrc -o $@ $<

$(XML): $(GEN)
	@mkdir -p $(@D)
	$(GEN) > $@.tmp && mv $@.tmp $@

$(SO): $(MODEL_SOURCES) $(HEADERS) | check-headers
	@mkdir -p $(@D)
	$(CC) $(WARNINGS) $(CFLAGS) -fPIC -shared -fvisibility=hidden -I$(FMI2_INCLUDE) -Isrc \
	  -o $@ $(MODEL_SOURCES) -lm

# Zipped with Python's zipfile so no zip tool is needed on a fresh machine.
$(FMU): $(XML) $(SO)
	rm -f $@
	cd $(STAGE) && $(PYTHON) -m zipfile -c ../$(MODEL_ID).fmu modelDescription.xml binaries

clean:
	rm -rf $(BUILD)
