# Two entry points: `make demo` runs the main job on a built-in default, `make test` runs the tests.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin

.PHONY: demo test test-fast lint bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q -e '.[test]'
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

bench: $(VENV)/.installed
	$(BIN)/python bench/derive.py
	$(BIN)/python bench/urdf.py
	$(BIN)/python bench/verify.py
	$(BIN)/python bench/simulate.py
	$(BIN)/python bench/export.py

clean:
	rm -rf $(VENV) build *.egg-info
