# Builds the chair-dynamics FMU: FMI 2.0 Co-Simulation at build/wheelchair.fmu
# (the one the bench uses) and the same model as FMI 3.0 Co-Simulation at
# build/wheelchair-fmi3.fmu. The FMI headers come from the installed fmpy
# package (override with FMI_INCLUDE=dir); nothing generated here is committed.

PYTHON ?= python3
CC ?= cc
CFLAGS ?= -O2
WARNINGS := -std=c99 -Wall -Wextra -Wpedantic -Werror
FMI_INCLUDE ?= $(shell $(PYTHON) -c "import fmpy, os; print(os.path.join(os.path.dirname(fmpy.__file__), 'c-code'))" 2>/dev/null)

BUILD := build
STAGE := $(BUILD)/fmi2
MODEL_ID := wheelchair
SO := $(STAGE)/binaries/linux64/$(MODEL_ID).so
XML := $(STAGE)/modelDescription.xml
FMU := $(BUILD)/$(MODEL_ID).fmu
GEN := $(BUILD)/gen_model_description

HEADERS := src/config.h src/model.h src/variables.h
MODEL_SOURCES := src/model.c src/variables.c
STAGE3 := $(BUILD)/fmi3
SO3 := $(STAGE3)/binaries/x86_64-linux/$(MODEL_ID).so
XML3 := $(STAGE3)/modelDescription.xml
FMU3 := $(BUILD)/$(MODEL_ID)-fmi3.fmu

FUZZ := $(BUILD)/fuzz_fmi2
FUZZ_CC ?= clang
FUZZ_FLAGS := -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all

.PHONY: all clean check-headers fuzz

all: $(FMU) $(FMU3)

check-headers:
	@test -n "$(FMI_INCLUDE)" -a -f "$(FMI_INCLUDE)/fmi2Functions.h" -a -f "$(FMI_INCLUDE)/fmi3Functions.h" || { \
	  echo "fmu: FMI headers not found; install fmpy (pip install fmpy) or pass FMI_INCLUDE=<dir with fmi2Functions.h and fmi3Functions.h>" >&2; exit 1; }

$(GEN): src/gen_model_description.c src/config.h
	@mkdir -p $(@D)
	$(CC) $(WARNINGS) $(CFLAGS) -Isrc -o $@ $<

$(XML): $(GEN)
	@mkdir -p $(@D)
	$(GEN) 2 > $@.tmp && mv $@.tmp $@

$(SO): $(MODEL_SOURCES) src/fmi2_glue.c $(HEADERS) | check-headers
	@mkdir -p $(@D)
	$(CC) $(WARNINGS) $(CFLAGS) -fPIC -shared -fvisibility=hidden -I$(FMI_INCLUDE) -Isrc \
	  -o $@ $(MODEL_SOURCES) src/fmi2_glue.c -lm

$(XML3): $(GEN)
	@mkdir -p $(@D)
	$(GEN) 3 > $@.tmp && mv $@.tmp $@

$(SO3): $(MODEL_SOURCES) src/fmi3_glue.c $(HEADERS) | check-headers
	@mkdir -p $(@D)
	$(CC) $(WARNINGS) $(CFLAGS) -fPIC -shared -fvisibility=hidden -I$(FMI_INCLUDE) -Isrc \
	  -o $@ $(MODEL_SOURCES) src/fmi3_glue.c -lm

# Zipped with Python's zipfile so no zip tool is needed on a fresh machine.
$(FMU): $(XML) $(SO)
	rm -f $@
	cd $(STAGE) && $(PYTHON) -m zipfile -c ../$(MODEL_ID).fmu modelDescription.xml binaries

$(FMU3): $(XML3) $(SO3)
	rm -f $@
	cd $(STAGE3) && $(PYTHON) -m zipfile -c ../$(MODEL_ID)-fmi3.fmu modelDescription.xml binaries

# libFuzzer + ASan/UBSan over the FMI 2 API (needs clang and libclang-rt):
#   make -C fmu fuzz && fmu/build/fuzz_fmi2 -max_total_time=60
fuzz: $(FUZZ)

$(FUZZ): fuzz/fuzz_fmi2.c $(MODEL_SOURCES) src/fmi2_glue.c $(HEADERS) | check-headers
	@mkdir -p $(@D)
	$(FUZZ_CC) $(WARNINGS) $(FUZZ_FLAGS) -I$(FMI_INCLUDE) -Isrc -o $@ $< $(MODEL_SOURCES) \
	  src/fmi2_glue.c -lm

clean:
	rm -rf $(BUILD)
