# Two entry points: `make demo` runs the main job on a built-in default, `make test` runs the tests.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
# CI installs the pinned versions of .ci/constraints.txt (make test CONSTRAINTS=.ci/constraints.txt);
# without it pip takes the newest releases (make test-newest checks them in a second environment).
CONSTRAINTS ?=

.PHONY: demo test test-fast test-newest lint bench clean cross-tools m4f

# The Cortex-M4F cross compiler and QEMU for the embedded tests (tests/test_export_m4f.py): installed
# with apt-get where it can (root, or sudo without a password); the tests say plainly when skipped.
CROSS_PACKAGES = gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm
cross-tools:
	@if command -v arm-none-eabi-gcc >/dev/null && command -v qemu-system-arm >/dev/null; then :; \
	elif command -v apt-get >/dev/null && [ "$$(id -u)" = 0 ]; then \
		apt-get update -qq && apt-get install -y -qq $(CROSS_PACKAGES) >/dev/null; \
	elif command -v apt-get >/dev/null && sudo -n true 2>/dev/null; then \
		sudo apt-get update -qq && sudo apt-get install -y -qq $(CROSS_PACKAGES) >/dev/null; \
	else echo "note: cannot install $(CROSS_PACKAGES): the Cortex-M4F tests will be skipped"; fi

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

$(VENV)/.installed: pyproject.toml $(CONSTRAINTS) | $(BIN)/python
	$(BIN)/python -m pip install -q -e '.[test]' $(if $(CONSTRAINTS),-c $(CONSTRAINTS))
	touch $@

demo: $(VENV)/.installed
	$(BIN)/usmc verify segbot
	$(BIN)/usmc linearize segbot
	$(BIN)/usmc synthesize segbot --rate-scan --out build/segbot --dt 0.002 --report
	@echo "report: build/segbot/report.pdf"
	@echo "run usmc as .venv/bin/usmc (or: source .venv/bin/activate), e.g. .venv/bin/usmc designs"

lint: $(VENV)/.installed
	$(BIN)/ruff check usmc tests bench examples
	$(BIN)/ruff format --check usmc tests bench examples
	$(BIN)/mypy

test: lint cross-tools
	$(BIN)/python -m pytest -q -n 2   # two worker processes (pytest-xdist): the suite takes about 8 min on 2 cores

test-fast: $(VENV)/.installed
	$(BIN)/python -m pytest -q -m "not slow" -x

test-newest:
	$(MAKE) test VENV=.venv-newest CONSTRAINTS=

bench: $(VENV)/.installed
	$(BIN)/python bench/derive.py
	$(BIN)/python bench/urdf.py
	$(BIN)/python bench/verify.py
	$(BIN)/python bench/simulate.py
	$(BIN)/python bench/export.py
	$(BIN)/python bench/export_m4f.py

# A single-precision export of DESIGN built for the Cortex-M4F, with its size and stack report.
DESIGN ?= segbot-hw-figure8-sampled
m4f: $(VENV)/.installed cross-tools
	$(BIN)/usmc synthesize $(DESIGN) --precision single --out build/m4f-$(DESIGN)
	$(BIN)/usmc export build/m4f-$(DESIGN) --target cortex-m4f
	$(MAKE) -C examples/firmware CONTROLLER=../../build/m4f-$(DESIGN)

clean:
	rm -rf $(VENV) .venv-newest build *.egg-info
