# Two commands do all the set-up on a fresh machine:
#   make demo   -> virtual environment, install, run the printer case study
#   make test   -> virtual environment, install with test extras, run the test suite
VENV ?= .venv
PY := $(VENV)/bin/python
OUT ?= printer_out

.PHONY: demo test install bench docs clean

$(VENV)/.installed: pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --upgrade pip
	$(PY) -m pip install ".[test]"
	touch $@

install: $(VENV)/.installed

demo: install
	$(VENV)/bin/mimoilc printer --out $(OUT)

test: install
	$(PY) -m pytest tests

docs: install
	$(PY) -m sphinx -W --keep-going -j auto -b html docs docs/_build/html

bench: install
	$(PY) benchmarks/run_all.py

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info docs/_build docs/api/generated docs/jupyter_execute
