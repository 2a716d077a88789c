# Two commands on a fresh machine: `make run` and `make test`.
# Both create .venv when it is missing and install the pinned dependencies
# (constraints.txt) and this package into it, so .venv/bin/arena exists.
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test lint format typecheck bench demos templates schema report screenshots fuzz clean

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -c constraints.txt -e '.[dev,ray]'
	@touch $(STAMP)

# The server on :$(PORT) (lobby, API, exhibition match) and the 3D viewer on
# :$(VIEWER_PORT) following it; Ctrl-C stops both. Ports in use elsewhere:
# `make run PORT=8100 VIEWER_PORT=8180`.
PORT        ?= 8000
VIEWER_PORT ?= 8080
run: $(STAMP)
	@$(BIN)/arena view --url http://127.0.0.1:$(PORT) --port $(VIEWER_PORT) & viewer=$$!; \
	trap 'kill $$viewer 2>/dev/null' EXIT INT TERM; \
	$(BIN)/arena serve --port $(PORT) --viewer-url http://127.0.0.1:$(VIEWER_PORT)

templates: $(STAMP)
	$(BIN)/arena learn --record-defaults

report: $(STAMP)
	$(BIN)/arena report

# The README's pictures, taken by the browser tests in a real headless Chromium.
screenshots: $(STAMP)
	ARENA_SCREENSHOTS=docs/screenshots $(BIN)/pytest -m browser tests/web

schema: $(STAMP)
	$(BIN)/python -m arena_core.protocol_schema

# pytest lists its 25 slowest tests: CI (.ci/run runs this) must stay well under 20 min.
# TEST_WORKERS pytest processes (pytest-xdist) share the test files, a file to one worker
# (its module fixtures: one server, one Chromium); most tests wait on real time (realtime
# matches, pages), so two can overlap on two cores. TEST_WORKERS=0: one process, as before.
TEST_WORKERS ?= 2
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/pytest -n $(TEST_WORKERS) --dist loadfile --durations=25

lint: $(STAMP)
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

typecheck: $(STAMP)
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/arena bench

# The long fuzzing run, not in CI: FUZZ_MESSAGES fuzzed websocket messages against
# arena serve, then Schemathesis over every REST operation (docs/server.md, "Fuzzing").
FUZZ_MESSAGES ?= 100000
fuzz: $(STAMP)
	nice -n 10 $(BIN)/python benchmarks/fuzz_server.py --messages $(FUZZ_MESSAGES)

clean:
	rm -rf $(VENV) .mypy_cache .ruff_cache .pytest_cache
