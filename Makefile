# Quick start: `make demo` and `make test`; both create .venv from nothing when it is missing.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test lint reproduce docs clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/jaxquad sweep sweeps/default.toml --out out/demo --overwrite --kernel

reproduce: $(STAMP)
	$(BIN)/jaxquad reproduce --out out/reproduce

# API reference from the docstrings (pdoc), HTML in $(API_DIR); any pdoc warning is an error, except the
# source lookup of the [weights] model, which pydantic builds from the Weights fields at import.
API_DIR ?= docs/api
docs: $(STAMP)
	$(BIN)/python -W error -W 'ignore:Cannot determine where jaxquad.tune.config._WeightsModel:UserWarning' -m pdoc --docformat restructuredtext --output-directory $(API_DIR) jaxquad '!jaxquad\._.*'

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check jaxquad tests benchmarks notebooks

# Notebooks run in their small size (JAXQUAD_NB_SIZE=small) under nbmake; unset, they run full size.
# loadgroup: each test file on one worker, each benchmark script a group of its own (tests/conftest.py);
# the ten slowest tests are listed at the end.
test: $(STAMP)
	$(BIN)/ruff check .
	JAXQUAD_NB_SIZE=small $(BIN)/python -m pytest -n 2 --dist loadgroup --durations=10 tests notebooks --nbmake

clean:
	rm -rf out .pytest_cache .ruff_cache
