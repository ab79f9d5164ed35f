# cableid — the two set-up commands are `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# the suite runs on two workers (pytest-xdist), a test file per worker at a time (a module's
# fixtures are built once); tests/conftest.py compiles the numba kernels before they start
TEST_WORKERS ?= 2

.PHONY: venv demo test bench fuzz lint clean data

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[test,bench,dev]"
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m cableid.demo pipelines/default.toml --out out

test: $(STAMP)
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadfile

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

fuzz: $(STAMP)
	$(BIN)/python benchmarks/fuzz.py

lint: $(STAMP)
	$(BIN)/ruff check cableid tests benchmarks
	$(BIN)/mypy cableid

data: $(STAMP)
	$(BIN)/python data/generate.py

clean:
	rm -rf $(VENV) out .pytest_cache
