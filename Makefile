# rkctl — every command a user needs. `make demo` and `make test` work on a fresh
# machine with Python >= 3.10 and a C compiler: the first run creates .venv/.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.rkctl-installed
CC     ?= cc
STRICT := -std=c99 -Wall -Wextra -Werror -pedantic

.PHONY: all venv codegen test demo bench bench-deps example clean help report compare embedded embedded-deps faults soak mutation mutation-unbiased rig-realtime \
        identify-study wheel matrix docs docs-deps bound remedy misra wcet

help:
	@echo "make demo     run the paper's three cases for both controllers into results/"
	@echo "make test     run the test suite"
	@echo "make mutation check that the tests reject known-wrong rules: EKF, FDI, controllers, C checks, metrics (docs/testing.md)"
	@echo "make mutation-unbiased  mutmut over the pure-Python modules, score per module into docs/testing.md"
	@echo "make codegen  regenerate the C kernels in generated/"
	@echo "make bench    measure kernels and controller steps into BENCHMARKS.md"
	@echo "make identify-study  the identification targets over 60 seeds into docs/identify.md (~30 min)"
	@echo "make compare  RK-NARMA-L2, RK-GPC, PI and NMPC on every case into results/compare/"
	@echo "make report   the full study (minutes): regenerate docs/reproduction.md and docs/figures/"
	@echo "make example  build and run the plain-C kernel example"
	@echo "make bound    the RK-EKF beside a smoother, a consistent filter and the PCRB, 50 noise seeds, into docs/estimation_bound.md (~1 min)"
	@echo "make remedy   estimator settings from the sensor noise over 50 seeds, beside the paper's, into docs/estimation_remedy.md (~1 min)"
	@echo "make faults   the fault benchmark: regenerate docs/faults.md's tables and docs/faults/"
	@echo "make soak     10^6-sample soak runs of both controllers, object mode and fused C (~2 min)"
	@echo "make rig-realtime  the rig tests paced against the wall clock (real time, restarts, slow PLC): on a quiet machine"
	@echo "make embedded flash/RAM of the C controller library on a Cortex-M4 (docs/embedding.md)"
	@echo "make embedded-deps  install the Cortex-M4 toolchain, QEMU, valgrind and cppcheck (Debian, as root)"
	@echo "make misra    MISRA C:2012 check of the controller C, summary per rule (docs/misra.md, ~2 min)"
	@echo "make wcet     instructions of every controller step on the emulated Cortex-M4, with faults (docs/embedding.md, ~10 min per model)"
	@echo "make wheel    sdist and a manylinux wheel in dist/ (python -m build, auditwheel repair)"
	@echo "make matrix   the wheel on Python 3.10-3.13 with a smoke set (nox; docs/matrix.md, ~5 min)"
	@echo "make docs     the API reference and docs/ pages as HTML in build/docs/ (Sphinx, warnings are errors)"
	@echo "make docs-deps  install Chromium for the rendering test of the docs (Debian, as root)"

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade "pip>=23.1"
	@# setuptools' one information box on editable installs ("Editable installation ..."): nothing to act on
	PYTHONWARNINGS="ignore:Editable installation" $(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

venv: $(STAMP)

codegen: $(STAMP)
	$(PY) -m rkctl.codegen --out generated
	$(PY) -m rkctl.settings docs/settings.md

# Two pytest workers (pytest-xdist), one test file per worker at a time: the suite's files are independent
# (each builds its models into its own temporary cache), and on two cores this halves the wall time
test: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist loadfile -m "not realtime"

# The rig's wall-clock tests (real-time pacing, a server killed and restarted, a slow PLC): timing, so on a quiet machine
rig-realtime: $(STAMP)
	$(PY) -m pytest -q -m realtime tests/test_rig.py tests/test_rig_plc.py

demo: $(STAMP)
	$(PY) -m rkctl reproduce --out results

compare: $(STAMP)
	$(PY) -m rkctl compare --out results/compare

# Not part of `make test`: runs ~250 closed loops and IPOPT at every sample of several of them.
report: $(STAMP)
	$(PY) -m rkctl report --out docs/reproduction.md

# The RK-EKF against an RTS smoother, a consistent filter and the PCRB over 50 noise seeds (~1 min; also in make report).
bound: $(STAMP)
	$(PY) -m rkctl.studies.bound --seeds 50 --out docs/estimation_bound.md

# Estimator settings derived from each case's sensor noise, over 50 seeds beside the paper's (~40 s; also in make report).
remedy: $(STAMP)
	$(PY) -m rkctl.studies.remedy --seeds 50 --out docs/estimation_remedy.md

# every declared fault, both controllers, nominal and noise cases (~30 s).
faults: $(STAMP)
	$(PY) -m rkctl faults --case nominal --case noise --doc docs/faults.md

# known-wrong rules (tools/mutation.py), each patched into a temporary copy of the
# repository; fails if the tests pass on any of them. Not part of `make test`.
mutation: $(STAMP)
	$(PY) tools/mutation.py

# The unbiased mutation run (tools/mutmut_run.py): mutmut (the mutation extra) generates every mutant of
# the pure-Python modules (metrics, settings, sim/scenario, sim/faults, the study keys and summaries,
# atomic), each group with the tests that cover it; equivalent survivors in tools/mutmut_equivalent.txt;
# writes the score per module into docs/testing.md. Not part of `make test` (see docs/testing.md for its time).
MUT_STAMP := $(VENV)/.rkctl-mutation-installed
$(MUT_STAMP): $(STAMP) pyproject.toml
	PYTHONWARNINGS="ignore:Editable installation" $(PY) -m pip install --quiet -e '.[test,mutation]'
	@touch $(MUT_STAMP)

mutation-unbiased: $(MUT_STAMP)
	$(PY) tools/mutmut_run.py --doc docs/testing.md

# The long soaks; `make test` runs the RK-NARMA-L2 ones (object mode and fused C).
soak: $(STAMP)
	RKCTL_SOAK=1 $(PY) -m pytest -q tests/test_soak.py

# rkctl[bench]: the identification benchmark's peers (scipy's least_squares, mopeds)
bench-deps: $(STAMP)
	$(PY) -m pip install --quiet -e '.[bench]'

bench: bench-deps
	$(PY) -m bench --out BENCHMARKS.md

# Identification study: coverage, convergence, time, optimal design, closed-loop J over 60 seeds (bench/identify_study.py).
identify-study: bench-deps
	$(PY) -m bench.identify_study --seeds 60 --doc docs/identify.md

build/tts_example: examples/c/tts_example.c generated/tts/tts.c generated/tts/tts.h
	@mkdir -p build
	$(CC) $(STRICT) -O2 -I generated/tts examples/c/tts_example.c generated/tts/tts.c -lm -o $@

example: build/tts_example
	./build/tts_example

# The Cortex-M4 cross toolchain (with newlib), QEMU for the emulated target, valgrind
# (tests/test_embedded.py), cppcheck with its MISRA addon (make misra). Installed with apt-get
# when missing and possible; never fails: without them the Cortex-M and MISRA tests skip and say why.
EMBEDDED_PKGS := gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm valgrind cppcheck
embedded-deps:
	@if command -v arm-none-eabi-gcc >/dev/null && command -v qemu-system-arm >/dev/null && command -v valgrind >/dev/null \
	    && command -v cppcheck >/dev/null \
	    && arm-none-eabi-gcc -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -print-file-name=librdimon.a | grep -q /; then \
	  echo "embedded-deps: toolchain present"; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  echo "embedded-deps: apt-get install $(EMBEDDED_PKGS)"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $(EMBEDDED_PKGS) >/dev/null) \
	    || echo "embedded-deps: WARNING: could not install $(EMBEDDED_PKGS); the Cortex-M4 tests will be skipped"; \
	else \
	  echo "embedded-deps: WARNING: not root or no apt-get; install $(EMBEDDED_PKGS) to run the Cortex-M4 tests"; \
	fi

# cppcheck's MISRA addon over embedded/rkctl_ctrl.c and every shipped model's <model>_ctrl.c
# (tools/misra.py); fails on a Required/Mandatory finding without a deviation in docs/misra.md.
# MISRA_RULE_TEXTS=<file>: your copy of the rule texts (cppcheck's --rule-texts format).
# Not part of `make test` (~1 min of cppcheck per generated file); tests/test_misra.py runs the library's part.
misra: $(STAMP)
	$(PY) tools/misra.py --out build/misra/summary.md $(if $(MISRA_RULE_TEXTS),--rule-texts $(MISRA_RULE_TEXTS))

# The measured part of the WCET argument (docs/embedding.md, "Worst-case execution time"): every
# sample of every shipped case, both controllers, both precisions, replayed and again with faults
# injected, on QEMU's Cortex-M4 with -icount (bench/wcet.py), and the minimal firmware's flash, RAM
# and painted stack (make -C embedded m4-min). Tables in build/wcet/. Not part of `make test`.
WCET_MODELS ?= tts quadruple_tank
wcet: $(STAMP) embedded-deps
	@mkdir -p build/wcet
	@for m in $(WCET_MODELS); do $(PY) -m bench.wcet --model $$m --out build/wcet/$$m.md || exit 1; done
	$(MAKE) -s -C embedded m4-min BUILD=$(CURDIR)/build/embedded | tee build/wcet/min_firmware.txt

embedded: embedded-deps
	@if command -v arm-none-eabi-gcc >/dev/null; then \
	  $(MAKE) -s -C embedded size BUILD=$(CURDIR)/build/embedded; \
	else echo "make embedded: arm-none-eabi-gcc not found (make embedded-deps)"; exit 1; fi

# A wheel the package index accepts: the sdist, the wheel built from it (python -m build), then
# auditwheel repair: it checks that the shipped kernel libraries need nothing beyond the manylinux
# policy (libc and libm only) and retags linux_x86_64 as manylinux_2_17_x86_64.
wheel: $(STAMP)
	rm -rf build/wheel dist
	$(PY) -m build --outdir build/wheel .
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" $(PY) -m auditwheel repair --wheel-dir dist build/wheel/rkctl-*-linux_*.whl
	cp build/wheel/rkctl-*.tar.gz dist/
	$(PY) -m auditwheel show dist/rkctl-*-manylinux*.whl

# Not part of `make test`: the wheel on every supported Python (noxfile.py, tools/smoke.py); writes docs/matrix.md.
matrix: wheel
	@rm -rf build/matrix; start=$$(date +%s); \
	$(PY) -m nox -f noxfile.py; status=$$?; \
	$(PY) tools/matrix_table.py build/matrix docs/matrix.md "$$(basename dist/rkctl-*-manylinux*.whl)" $$(( $$(date +%s) - start )); \
	exit $$status

# The API reference from the NumPy docstrings with the docs/*.md pages (docs/conf.py), warnings as errors.
docs: $(STAMP)
	$(PY) -m sphinx -W --keep-going -q -b html -d build/docs/.doctrees docs build/docs

# Chromium for tests/test_api_docs.py's rendering check. Never fails: without it that test skips and says why.
DOCS_PKGS := chromium
docs-deps:
	@if command -v chromium >/dev/null || command -v chromium-browser >/dev/null; then \
	  echo "docs-deps: chromium present"; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  echo "docs-deps: apt-get install $(DOCS_PKGS)"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $(DOCS_PKGS) >/dev/null) \
	    || echo "docs-deps: WARNING: could not install $(DOCS_PKGS); the browser test of the docs will be skipped"; \
	else \
	  echo "docs-deps: WARNING: not root or no apt-get; install $(DOCS_PKGS) to run the browser test of the docs"; \
	fi

clean:
	rm -rf build results dist .pytest_cache .nox
