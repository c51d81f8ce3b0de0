# Two commands do everything on a fresh machine (see README):
#   make run    install into .venv, then run the main job on a small grid
#               (LEVEL=smoke, NP=2, CASE=cases/hoverfly.toml; e.g.
#               make run LEVEL=coarse NP=4)
#   make test   install into .venv, then run the test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
export NUMBA_CACHE_DIR ?= $(CURDIR)/.numba_cache

.PHONY: install run test test-slow test-install bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	$(BIN)/flapcfd compile cases/hoverfly.toml
	touch $(STAMP)

install: $(STAMP)

# The main job: the hoverfly case (cases/hoverfly.toml) through the whole
# pipeline (trim, 28-point series, fits, derivatives, linear analysis) with
# the CFD on grid level $(LEVEL), MPI on $(NP) ranks (mpiexec from the mpich
# wheel in .venv/bin; the evaluations running at once share the machine's
# numba threads, so a lone trim step may use all cores: flapcfd/threads.py),
# then the report.
# Writes results/hoverfly-cfd-$(LEVEL).h5 (the CFD run files with their
# checkpoints in results/hoverfly-cfd-$(LEVEL).runs/) and
# results/hoverfly-cfd-$(LEVEL)-report/report.md with its figures.  Run it
# again after an interruption: finished runs are reused.  CASE= runs another
# case file (e.g. cases/hoverfly-3point.toml, half the series runs) and
# RESULTS= names another results file.
CASE    ?= cases/hoverfly.toml
LEVEL   ?= smoke
NP      ?= 2
RESULTS ?= results/$(basename $(notdir $(CASE)))-cfd-$(LEVEL).h5

run: install
	$(BIN)/mpiexec -n $(NP) $(BIN)/derivs run $(CASE) --aero cfd --level $(LEVEL) --out $(RESULTS)
	$(BIN)/derivs report $(RESULTS)

test: install
	$(BIN)/python -m pytest -q

test-slow: install
	$(BIN)/python -m pytest -q -m slow

# A normal (non-editable) install into a fresh venv, used from outside the
# checkout (flapcfd grid, flapcfd run, derivs run); part of CI.
test-install:
	bash .ci/install-check

bench: install
	$(BIN)/python benchmarks/run_all.py --quick

clean:
	rm -rf results .pytest_cache .numba_cache
