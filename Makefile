# Every target creates the virtual environment when it is missing.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup run test lint typecheck docs bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

setup: $(STAMP)  ## create .venv and install qdmod with its dev tools

run: $(STAMP)  ## the main job: a short MAP-Elites run on the modular-robot benchmark
	$(BIN)/qdmod run --strategy map-elites --task locomotion --terrain flat \
		--evaluations 300 --init-size 100 --batch-size 50 --seed 1 --workers 2 \
		--out runs/quickstart-$$(date +%Y%m%d-%H%M%S)

test: $(STAMP)  ## the test suite
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .

typecheck: $(STAMP)  ## mypy over qdmod/ (settings in pyproject.toml)
	$(BIN)/mypy

docs: $(STAMP)  ## the documentation site, warnings as errors (HTML in build/site/)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

bench: $(STAMP)  ## the performance suite: one table of the library's costs
	$(BIN)/qdmod bench perf

clean:
	rm -rf $(VENV) runs .pytest_cache
