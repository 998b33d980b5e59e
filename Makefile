# Two entry points for a fresh clone: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
OUT := uavap-out

.PHONY: demo test lint clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

# Re-install only when the project metadata changes.
# An editable install writes no bytecode, and environments that set
# PYTHONDONTWRITEBYTECODE never cache it: compile it once (halves the start of a command).
$(VENV)/.stamp-install: pyproject.toml Makefile | $(PY)
	$(PY) -m pip install --quiet -e .
	$(PY) -m compileall -q src
	touch $@

$(VENV)/.stamp-test: pyproject.toml Makefile | $(PY)
	$(PY) -m pip install --quiet -e ".[test,sweep,parquet]"
	$(PY) -m compileall -q src
	touch $@ $(VENV)/.stamp-install

# Reproduce the paper (Figs. 3-6, large-T properties, summary) into $(OUT)/ (~30 s).
demo: $(VENV)/.stamp-install
	$(VENV)/bin/uavap reproduce --out $(OUT)

# One pytest worker per core, at most 4 (pytest-xdist): the suite takes 60 % of its serial time
# on two cores.
test: $(VENV)/.stamp-test
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q -n auto --maxprocesses 4

lint: $(VENV)/.stamp-test
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

clean:
	rm -rf $(OUT) .pytest_cache .ruff_cache
