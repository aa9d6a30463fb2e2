# runlab: `make run` runs the whole pipeline on the embedded default data, `make test` the tests.
# Both create the virtual environment on first use (torch first, pinned, CPU build).

VENV ?= .venv
PY := $(VENV)/bin/python
PYTHON ?= python3
SHARED_MENAGERIE := $(abspath ../shared/menagerie)
ifeq ($(origin MENAGERIE_ROOT), undefined)
ifneq ($(wildcard $(SHARED_MENAGERIE)/unitree_g1),)
export MENAGERIE_ROOT := $(SHARED_MENAGERIE)
endif
endif

.PHONY: setup run test test-all lint bench clean

$(VENV)/.installed: pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -c constraints.txt -e '.[dev,ray,warp]'
	touch $@

setup: $(VENV)/.installed

run: setup
	$(PY) workflow.py all

test: setup
	$(PY) -m pytest -q

test-all: setup
	$(PY) -m pytest -q -m ''

lint: setup
	$(VENV)/bin/ruff check . && $(VENV)/bin/ruff format --check .

bench: setup
	$(PY) benchmarks/retarget.py

clean:
	rm -rf data .pytest_cache
