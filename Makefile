# GraspLab. Test runs use two pytest workers with one thread each (OMP_NUM_THREADS=1),
# since two workers with two torch threads each oversubscribe the two cores.
# Every target sets itself up in .venv first (idempotent: it reinstalls
# only when environment.txt or pyproject.toml changed).
#   make lab     open JupyterLab on notebooks/ (LAB_ARGS="--no-browser --port 8899")
#   make test    everything CI runs
#   make data    build the small synthetic set (SIZE=full for the NeuroGrasp-sized one)
#   make bench   the benchmark table (installs benchmark-only peers)
#   make mutants mutation testing of the core modules with mutmut (not part of CI; MUTANTS="dvs whitening")
#   make clean-notebooks  strip outputs from the working copies of the notebooks

SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.grasplab-installed
LAB_ARGS ?=
# Jupyter refuses to start as root (containers, CI) without this flag
ROOT_FLAG := $(if $(filter 0,$(shell id -u)),--allow-root,)
SIZE ?= small
PYTEST_ARGS ?=
MUTANTS ?=
MUTANT_JOBS ?= 1

.PHONY: setup lab test unit notebooks clean-notebooks data bench mutants

$(STAMP): environment.txt pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r environment.txt
	$(PY) -m pip install -q --no-deps --no-build-isolation -e . || $(PY) -m pip install -q --no-deps -e .
	@touch $(STAMP)

# setup also installs nbstripout's git filter (git add strips notebook outputs) and the lab's kernelspec
setup: $(STAMP)
	@$(PY) tools/check_notebooks_clean.py --install
	@$(PY) -m course_lib doctor --quiet

lab: setup
	$(PY) -m jupyter lab --notebook-dir=notebooks $(ROOT_FLAG) $(LAB_ARGS)

test: setup unit notebooks

unit: setup
	$(PY) tools/check_notebooks_clean.py notebooks
	OMP_NUM_THREADS=1 $(PY) -m pytest tests course_lib --doctest-modules -q -n 2 $(PYTEST_ARGS)

notebooks: setup
	COURSE_DATA=tiny MPLBACKEND=Agg OMP_NUM_THREADS=1 $(PY) -m pytest -q -n 2 --dist loadfile --nbval-lax --nbval-current-env notebooks \
		-p no:cacheprovider --junitxml=.nbval-report.xml $(PYTEST_ARGS)
	$(PY) tools/check_nbval_ran.py .nbval-report.xml notebooks

clean-notebooks: setup
	$(PY) tools/check_notebooks_clean.py --fix notebooks

data: setup
	$(PY) -m course_lib data --size $(SIZE) --out data/generated

bench: setup
	$(PY) -m pip install -q -r requirements-bench.txt
	$(PY) -m benchmarks

mutants: setup
	$(PY) -m pip install -q "$$(grep -E '^mutmut==' requirements-bench.txt)"
	$(PY) tools/mutants.py --jobs $(MUTANT_JOBS) $(MUTANTS)
