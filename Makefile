# rkctl — every command a user needs. `make demo` and `make test` work on a fresh
# machine with Python >= 3.10 and a C compiler: the first run creates .venv/.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.rkctl-installed
CC     ?= cc
STRICT := -std=c99 -Wall -Wextra -Werror -pedantic

.PHONY: all venv codegen test demo bench example clean help report compare

help:
	@echo "make demo     run the paper's three cases for both controllers into results/"
	@echo "make test     run the test suite"
	@echo "make codegen  regenerate the C kernels in generated/"
	@echo "make bench    measure kernels and controller steps into BENCHMARKS.md"
	@echo "make compare  RK-NARMA-L2, RK-GPC, PI and NMPC on every case into results/compare/"
	@echo "make report   the full study (minutes): regenerate docs/reproduction.md and docs/figures/"
	@echo "make example  build and run the plain-C kernel example"

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade "pip>=23.1"
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

venv: $(STAMP)

codegen: $(STAMP)
	$(PY) -m codegen --out generated

test: $(STAMP)
	$(PY) -m pytest -q

demo: $(STAMP)
	$(PY) -m rkctl reproduce --out results

compare: $(STAMP)
	$(PY) -m rkctl compare --out results/compare

# Not part of `make test`: runs ~250 closed loops and IPOPT at every sample of several of them.
report: $(STAMP)
	$(PY) -m rkctl report --out docs/reproduction.md

bench: $(STAMP)
	$(PY) -m bench --out BENCHMARKS.md

build/tts_example: examples/c/tts_example.c generated/tts/tts.c generated/tts/tts.h
	@mkdir -p build
	$(CC) $(STRICT) -O2 -I generated/tts examples/c/tts_example.c generated/tts/tts.c -lm -o $@

example: build/tts_example
	./build/tts_example

clean:
	rm -rf build results .pytest_cache
