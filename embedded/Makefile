# Builds of the controller library (rkctl_ctrl.c + generated <model>_ctrl.c) and
# its closed-loop test program, for the host and for a Cortex-M4.
#
#   make -C embedded size                 flash/RAM of the library on Cortex-M4 (double, float)
#   make -C embedded host CASES=...       host closed-loop test (double)
#   make -C embedded asan CASES=...       the same with AddressSanitizer + UBSan
#   make -C embedded host-api asan-api SCRIPT=...   API checks (settings, misuse, bad inputs)
#   make -C embedded m4-double m4-float CASES=...   ELF files for QEMU mps2-an386
#   make -C embedded bench CASES=...      host timing of the step
#   make -C embedded m4-bench CASES=...   instruction count of the step on QEMU (-icount), every sample
#   make -C embedded m4-min               flash/RAM of a minimal firmware with only the double NARMA-L2 step
#
# CASES (the closed-loop runs) and SCRIPT (a sequence of bad inputs) are headers
# written by embedded/harness.py (the pytest tests and `make bench` do that). Nothing is built into the source tree:
# everything goes to $(BUILD).

MODEL      ?= tts
GEN        ?= ../generated/$(MODEL)
BUILD      ?= ../build/embedded
CASES      ?= $(BUILD)/cases.h
SCRIPT     ?= $(BUILD)/script.h
CC         ?= cc
ARM_PREFIX ?= arm-none-eabi-
ARM_CC     := $(ARM_PREFIX)gcc
ARM_SIZE   := $(ARM_PREFIX)size

STRICT := -std=c99 -Wall -Wextra -Werror -pedantic
HAND   := $(STRICT) -Wconversion -Wshadow
OPT    := -O2 -fno-math-errno
M4     := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
SAN    := -O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=all

CTRL_DEFS  := -I$(GEN) -I. -DRKCTL_MODEL_HEADER='"$(MODEL)_ctrl.h"'
PLANT_DEFS := -I$(GEN) -DPLANT_HEADER='"$(MODEL)_plant.h"' -DPLANT_STEP=$(MODEL)_plant_step -DPLANT_OUTPUT=$(MODEL)_plant_output
TEST_DEFS  := $(CTRL_DEFS) -Itest -I$(dir $(CASES)) -DRKCTL_CASES_HEADER='"$(notdir $(CASES))"'

LIB_SRC  := rkctl_ctrl.c $(GEN)/$(MODEL)_ctrl.c
DEPS     := rkctl_ctrl.h $(LIB_SRC) $(GEN)/$(MODEL)_ctrl.h

.PHONY: all host asan host-api asan-api m4-double m4-float m4-bench m4-min size bench check-strict clean

all: size

# ---- host ----------------------------------------------------------------------
# $(1) = variant dir, $(2) = flags
define host_prog
$(BUILD)/$(1)/lib.stamp: $(DEPS)
	@mkdir -p $$(@D)
	$(CC) $(HAND) $(2) $(CTRL_DEFS) -c rkctl_ctrl.c -o $$(@D)/rkctl_ctrl.o
	$(CC) $(STRICT) $(2) -I$(GEN) -c $(GEN)/$(MODEL)_ctrl.c -o $$(@D)/ctrl.o
	@touch $$@

$(BUILD)/$(1)/closed_loop: $(BUILD)/$(1)/lib.stamp test/closed_loop.c test/plant_sim.c test/plant_sim.h $(CASES) $(GEN)/$(MODEL)_plant.c
	$(CC) $(STRICT) $(2) $(TEST_DEFS) -c test/closed_loop.c -o $$(@D)/closed_loop.o
	$(CC) $(STRICT) $(2) $(PLANT_DEFS) -c test/plant_sim.c -o $$(@D)/plant_sim.o
	$(CC) $(STRICT) $(2) -I$(GEN) -c $(GEN)/$(MODEL)_plant.c -o $$(@D)/plant.o
	$(CC) $(2) $$(@D)/closed_loop.o $$(@D)/rkctl_ctrl.o $$(@D)/ctrl.o $$(@D)/plant_sim.o $$(@D)/plant.o -lm -o $$@

$(BUILD)/$(1)/api_check: $(BUILD)/$(1)/lib.stamp test/api_check.c $(SCRIPT)
	$(CC) $(STRICT) $(2) $(CTRL_DEFS) -I$(dir $(SCRIPT)) -DRKCTL_SCRIPT_HEADER='"$(notdir $(SCRIPT))"' -c test/api_check.c -o $$(@D)/api_check.o
	$(CC) $(2) $$(@D)/api_check.o $$(@D)/rkctl_ctrl.o $$(@D)/ctrl.o -lm -o $$@
endef

$(eval $(call host_prog,host,$(OPT) -g))
$(eval $(call host_prog,asan,$(SAN)))

host: $(BUILD)/host/closed_loop
asan: $(BUILD)/asan/closed_loop
host-api: $(BUILD)/host/api_check
asan-api: $(BUILD)/asan/api_check

$(BUILD)/host/bench_step: $(DEPS) test/bench_step.c test/plant_sim.c $(CASES) $(GEN)/$(MODEL)_plant.c
	@mkdir -p $(@D)
	$(CC) $(STRICT) -O3 -fno-math-errno -g $(TEST_DEFS) -c test/bench_step.c -o $(@D)/bench_step.o
	$(CC) $(HAND) -O3 -fno-math-errno -g $(CTRL_DEFS) -c rkctl_ctrl.c -o $(@D)/bench_rkctl_ctrl.o
	$(CC) $(STRICT) -O3 -fno-math-errno -g -I$(GEN) -c $(GEN)/$(MODEL)_ctrl.c -o $(@D)/bench_ctrl.o
	$(CC) $(STRICT) -O2 $(PLANT_DEFS) -c test/plant_sim.c -o $(@D)/bench_plant_sim.o
	$(CC) $(STRICT) -O2 -I$(GEN) -c $(GEN)/$(MODEL)_plant.c -o $(@D)/bench_plant.o
	$(CC) $(@D)/bench_step.o $(@D)/bench_rkctl_ctrl.o $(@D)/bench_ctrl.o $(@D)/bench_plant_sim.o $(@D)/bench_plant.o -lm -o $@

bench: $(BUILD)/host/bench_step

# The hand-written library alone, both precisions, every warning that matters.
check-strict:
	@mkdir -p $(BUILD)/strict
	$(CC) $(HAND) $(OPT) $(CTRL_DEFS) -c rkctl_ctrl.c -o $(BUILD)/strict/d.o
	$(CC) $(HAND) $(OPT) -Dcasadi_real=float $(CTRL_DEFS) -c rkctl_ctrl.c -o $(BUILD)/strict/f.o
	$(CC) $(STRICT) $(OPT) -I$(GEN) -c $(GEN)/$(MODEL)_ctrl.c -o $(BUILD)/strict/gd.o
	$(CC) $(STRICT) $(OPT) -Dcasadi_real=float -I$(GEN) -c $(GEN)/$(MODEL)_ctrl.c -o $(BUILD)/strict/gf.o

# ---- Cortex-M4 -------------------------------------------------------------------
# $(1) = variant (double|float), $(2) = extra flags for the controller side
# -fcallgraph-info=su (GCC >= 10): <object>.ci, the call graph with each function's stack, for the
# static part of the WCET argument (bench/wcet.py: no recursion, the deepest path); no effect on the code.
CALLGRAPH := $(shell $(ARM_CC) --help=common 2>/dev/null | grep -q -- -fcallgraph-info && echo -fcallgraph-info=su)
ARM_FLAGS := $(M4) $(OPT) -ffunction-sections -fdata-sections -fstack-usage $(CALLGRAPH)

define m4_prog
$(BUILD)/m4-$(1)/lib.stamp: $(DEPS)
	@mkdir -p $$(@D)
	$(ARM_CC) $(HAND) $(ARM_FLAGS) $(2) $(CTRL_DEFS) -c rkctl_ctrl.c -o $$(@D)/rkctl_ctrl.o
	$(ARM_CC) $(STRICT) $(ARM_FLAGS) $(2) -I$(GEN) -c $(GEN)/$(MODEL)_ctrl.c -o $$(@D)/ctrl.o
	$(ARM_CC) $(STRICT) $(ARM_FLAGS) $(2) $(CTRL_DEFS) -c test/size_probe.c -o $$(@D)/size_probe.o
	@touch $$@

$(BUILD)/m4-$(1)/closed_loop.elf: $(BUILD)/m4-$(1)/lib.stamp test/closed_loop.c test/plant_sim.c $(CASES) $(GEN)/$(MODEL)_plant.c target/startup.c target/mps2_an386.ld
	$(ARM_CC) $(STRICT) $(ARM_FLAGS) $(2) $(TEST_DEFS) -c test/closed_loop.c -o $$(@D)/closed_loop.o
	$(ARM_CC) $(STRICT) $(ARM_FLAGS) $(PLANT_DEFS) -c test/plant_sim.c -o $$(@D)/plant_sim.o
	$(ARM_CC) $(STRICT) $(ARM_FLAGS) -I$(GEN) -c $(GEN)/$(MODEL)_plant.c -o $$(@D)/plant.o
	$(ARM_CC) -std=c99 -Wall -Wextra -Werror $(ARM_FLAGS) -c target/startup.c -o $$(@D)/startup.o
	$(ARM_CC) $(M4) --specs=rdimon.specs -nostartfiles -Wl,--gc-sections -Ttarget/mps2_an386.ld \
	  $$(@D)/startup.o $$(@D)/closed_loop.o $$(@D)/rkctl_ctrl.o $$(@D)/ctrl.o $$(@D)/plant_sim.o $$(@D)/plant.o \
	  -lm -lc -lrdimon -o $$@

$(BUILD)/m4-$(1)/bench_step.elf: $(BUILD)/m4-$(1)/closed_loop.elf test/bench_step.c
	$(ARM_CC) $(STRICT) $(ARM_FLAGS) $(2) $(TEST_DEFS) -DBENCH_SYSTICK -c test/bench_step.c -o $$(@D)/bench_step.o
	$(ARM_CC) $(M4) --specs=rdimon.specs -nostartfiles -Wl,--gc-sections -Ttarget/mps2_an386.ld \
	  $$(@D)/startup.o $$(@D)/bench_step.o $$(@D)/rkctl_ctrl.o $$(@D)/ctrl.o $$(@D)/plant_sim.o $$(@D)/plant.o \
	  -lm -lc -lrdimon -o $$@
endef

$(eval $(call m4_prog,double,))
$(eval $(call m4_prog,float,-Dcasadi_real=float))

m4-double: $(BUILD)/m4-double/closed_loop.elf
m4-float: $(BUILD)/m4-float/closed_loop.elf
m4-bench: $(BUILD)/m4-double/bench_step.elf $(BUILD)/m4-float/bench_step.elf

# A minimal firmware (target/min_firmware.c: start-up, default settings, init, the double RK-NARMA-L2
# step in a loop; newlib-nano's libm, libgcc's soft double) linked with --gc-sections: its flash
# (text + data) and static RAM (data + bss); the stack its init and steps reach, measured on QEMU by
# painting it (the probe build, MIN_FW_PROBE; needs qemu-system-arm).
MIN_LINK := $(M4) --specs=nano.specs -nostartfiles -Wl,--gc-sections -Ttarget/mps2_an386.ld
$(BUILD)/m4-min/min_fw.elf: $(BUILD)/m4-double/lib.stamp target/min_firmware.c target/mps2_an386.ld
	@mkdir -p $(@D)
	$(ARM_CC) -std=c99 -Wall -Wextra -Werror $(ARM_FLAGS) $(CTRL_DEFS) -c target/min_firmware.c -o $(@D)/min_firmware.o
	$(ARM_CC) -std=c99 -Wall -Wextra -Werror $(ARM_FLAGS) $(CTRL_DEFS) -DMIN_FW_PROBE -c target/min_firmware.c -o $(@D)/min_probe.o
	$(ARM_CC) $(MIN_LINK) $(@D)/min_firmware.o $(BUILD)/m4-double/rkctl_ctrl.o $(BUILD)/m4-double/ctrl.o -lm -lc -lgcc -o $@
	$(ARM_CC) $(MIN_LINK) --specs=rdimon.specs $(@D)/min_probe.o $(BUILD)/m4-double/rkctl_ctrl.o $(BUILD)/m4-double/ctrl.o \
	  -lm -lc -lrdimon -lgcc -o $(@D)/min_probe.elf

m4-min: $(BUILD)/m4-min/min_fw.elf
	@echo "== minimal firmware, casadi_real = double, RK-NARMA-L2 step only, --gc-sections ($(M4) $(OPT))"
	@$(ARM_SIZE) -A $< | awk '$$1 ~ /^\.((isr_vector|text|ARM\\.ex|data|bss|init_array|fini_array|preinit_array))/ { print "  " $$1, $$2 }'
	@$(ARM_SIZE) -A $< | awk '$$1 ~ /^\.((isr_vector|text|ARM\\.ex|data|init_array|fini_array|preinit_array))/ { f += $$2 } $$1 ~ /^\.(data|bss)/ { r += $$2 } END { printf "flash %d bytes (text + data), static RAM %d bytes (data + bss)\n", f, r }'
	@if command -v qemu-system-arm >/dev/null; then \
	  qemu-system-arm -M mps2-an386 -nographic -monitor none -serial none -semihosting-config enable=on,target=native \
	    -kernel $(BUILD)/m4-min/min_probe.elf; \
	else echo "stack: not measured (qemu-system-arm not found)"; fi

# Flash and RAM of the controller library on a Cortex-M4 (no test program, no libc):
# text+data go to flash, data+bss to RAM; the controller struct itself is the
# application's static variable (size_probe.o's .bss); stack from -fstack-usage.
size: $(BUILD)/m4-double/lib.stamp $(BUILD)/m4-float/lib.stamp
	@for v in double float; do \
	  d=$(BUILD)/m4-$$v; \
	  echo "== Cortex-M4 ($(M4)), casadi_real = $$v, $(OPT)"; \
	  $(ARM_SIZE) -t $$d/rkctl_ctrl.o $$d/ctrl.o; \
	  echo "largest functions (bytes of flash; a firmware linked with --gc-sections keeps only the step it calls):"; \
	  $(ARM_SIZE) -A $$d/rkctl_ctrl.o $$d/ctrl.o | awk '$$1 ~ /^\.text\./ && $$2 >= 100 { sub(/^\.text\./, "", $$1); printf "  %-28s %7d\n", $$1, $$2 }'; \
	  echo "RAM: controller struct ($(MODEL)_ctrl, static) $$($(ARM_SIZE) -A $$d/size_probe.o | awk '$$1 ~ /^\.bss/ { s += $$2 } END { print s }') bytes"; \
	  echo "stack (bytes, -fstack-usage; a step needs the generated function's plus step's and the wrapper's):"; \
	  cat $$d/rkctl_ctrl.su $$d/ctrl.su | awk -F'\t' '$$2 >= 16 { n = split($$1, a, ":"); printf "  %-28s %7d\n", a[n], $$2 }'; \
	done

clean:
	rm -rf $(BUILD)
