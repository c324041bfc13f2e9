# valter: every target creates .venv and installs from this repository's own files.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
ARGS   ?=
# pytest-xdist workers for make test (2: this project's machines have two cores)
WORKERS ?= 2
# Python writes the bytecode of valter's own modules once and reuses it: with
# PYTHONDONTWRITEBYTECODE set (some images set it), each of the hundreds of processes the
# tests and the demo start compiled them from source again, about 0.5 s each
unexport PYTHONDONTWRITEBYTECODE

.PHONY: demo test lint format fuzz bench faults soak install clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,bench,fast]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/valter demo $(ARGS)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

# two phases: the suite on $(WORKERS) workers, then alone the tests whose verdicts judge
# processes on the wall clock (a second worker's load would starve them); the slowest tests
# are listed, so a log shows where the suite's time goes
test: lint
	$(BIN)/python -m pytest -n $(WORKERS) --dist loadgroup -m 'not fuzz and not wallclock' --durations=25 $(ARGS)
	$(BIN)/python -m pytest -m 'wallclock and not fuzz' --durations=8 $(ARGS)

fuzz: $(STAMP)
	VALTER_FUZZ=1 $(BIN)/python -m pytest -m 'fuzz or not fuzz' -p no:cacheprovider tests/test_fuzz_codec.py $(ARGS)

bench: $(STAMP)
	$(BIN)/python -m bench $(ARGS)

faults: $(STAMP)
	$(BIN)/python -m bench.faults --doc docs/reliability.md $(ARGS)

soak: $(STAMP)
	$(BIN)/python -m bench.soak --doc docs/benchmarks.md $(ARGS)

clean:
	rm -rf $(VENV) demo-out .pytest_cache .ruff_cache .hypothesis
