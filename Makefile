# Every target creates the virtual environment when it is missing, and installs qdmod
# with its dev tools into it. A virtual environment this Makefile did not create
# (`make docs VENV=~/envs/mine`) is used as it is: nothing is ever installed into it,
# nor is it removed by `make clean`; a tool it lacks is an error saying so.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Written into the virtual environments this Makefile creates.
MADE := $(VENV)/.made-by-make

# Whether VENV is this Makefile's: not there yet, marked as made here, or the default
# .venv set up by an earlier version of this Makefile (which wrote no mark).
OWN := $(or $(if $(wildcard $(BIN)/python),,new),$(wildcard $(MADE)),$(if $(filter .venv,$(VENV)),$(wildcard $(STAMP))))
SETUP := $(if $(OWN),$(STAMP),foreign-venv)

# $(call need,TOOL): the recipe line that stops with what to do if VENV has no TOOL.
need = @test -x $(BIN)/$(1) || { echo "make: $(BIN)/$(1) is missing; $(VENV) was not created by this Makefile, so nothing is installed into it: install qdmod there yourself ($(BIN)/python -m pip install -e '.[dev]'), or leave VENV unset to use .venv"; exit 1; }

.PHONY: setup run test lint typecheck docs bench clean foreign-venv

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	touch $(MADE)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

foreign-venv:
	@echo "make: $(VENV) was not created by this Makefile: using it as it is, installing nothing into it"

setup: $(SETUP)  ## create .venv and install qdmod with its dev tools

run: $(SETUP)  ## the main job: a short MAP-Elites run on the modular-robot benchmark
	$(call need,qdmod)
	$(BIN)/qdmod run --strategy map-elites --task locomotion --terrain flat \
		--evaluations 300 --init-size 100 --batch-size 50 --seed 1 --workers auto \
		--out runs/quickstart-$$(date +%Y%m%d-%H%M%S)

test: $(SETUP)  ## the test suite
	$(call need,python)
	$(BIN)/python -m pytest -q

lint: $(SETUP)
	$(call need,ruff)
	$(BIN)/ruff check .

typecheck: $(SETUP)  ## mypy over qdmod/ (settings in pyproject.toml)
	$(call need,mypy)
	$(BIN)/mypy

docs: $(SETUP)  ## the documentation site, warnings as errors (HTML in build/site/)
	$(call need,mkdocs)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

bench: $(SETUP)  ## the performance suite: one table of the library's costs
	$(call need,qdmod)
	$(BIN)/qdmod bench perf

clean:  ## runs and caches, and VENV if this Makefile created it
	rm -rf runs .pytest_cache $(if $(OWN),$(VENV))
