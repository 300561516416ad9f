# Two entry points, both self-contained on a fresh machine:
#   make run   — set up .venv and run the main job on the bundled example (no hardware, no ../shared)
#   make test  — set up .venv with test extras and run the whole suite
#   make firmware — build the ADIS16354 bridge sketch for the ATmega328P (needs gcc-avr, avr-libc,
#                   arduino-core-avr) and print its flash and RAM use
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

export RERUN_ANALYTICS ?= 0
export MPLBACKEND ?= Agg
# the base of numba's kernel cache: `import ins` uses a subdirectory keyed by the sources (ins/kernel_cache.py)
export NUMBA_CACHE_DIR ?= $(CURDIR)/.numba-cache

.PHONY: run test venv bench clean firmware-test firmware

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

# Reinstall only when the project metadata changes (the venv is about 1.1 GB).
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q -e ".[test]"
	-$(BIN)/rerun analytics disable >/dev/null 2>&1
	touch $(STAMP)

venv: $(STAMP)

run: $(STAMP)
	$(BIN)/python -m ins.example

firmware-test:
	$(MAKE) -C drivers/firmware test

firmware:
	$(MAKE) -C drivers/firmware avr

test: $(STAMP)
	$(BIN)/python -m pytest -q -p no:cacheprovider

bench: $(STAMP)
	$(BIN)/python -m pip install -q -e ".[bench]"
	@for b in tools/bench_*.py; do echo "== $$b"; $(BIN)/python $$b; done

clean:
	rm -rf $(VENV) .numba-cache build *.egg-info
