# Two entry points: `make demo` runs the main job on a built-in default, `make test` runs the tests.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
# CI installs the pinned versions of .ci/constraints.txt (make test CONSTRAINTS=.ci/constraints.txt);
# without it pip takes the newest releases (make test-newest checks them in a second environment).
CONSTRAINTS ?=

.PHONY: demo test test-fast test-newest lint bench clean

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

test: lint
	$(BIN)/python -m pytest -q -n 2   # two worker processes (pytest-xdist): the suite takes about 6 min on 2 cores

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

clean:
	rm -rf $(VENV) .venv-newest build *.egg-info
