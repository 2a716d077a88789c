# Two commands on a fresh machine: `make run` and `make test`.
# Both create .venv when it is missing and install the pinned dependencies
# (constraints.txt) and this package into it, so .venv/bin/arena exists.
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test lint format typecheck bench demos templates schema report clean

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -c constraints.txt -e '.[dev,ray]'
	@touch $(STAMP)

run: $(STAMP)
	$(BIN)/arena serve

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/pytest

lint: $(STAMP)
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

typecheck: $(STAMP)
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/arena bench

clean:
	rm -rf $(VENV) .mypy_cache .ruff_cache .pytest_cache
