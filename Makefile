# Two commands do everything on a fresh machine (Python 3.11+):
#   make demo   - create .venv, install, and run the main job on its built-in default
#   make test   - create .venv, install, and run the test suite
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
OUT    ?= out/demo
STAMP  := $(VENV)/.installed

.PHONY: demo test test-slow lint bench clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	MAVLINK20=1 $(VENV)/bin/pvtpp bench demo --out $(OUT)

test: $(STAMP)
	MAVLINK20=1 $(PY) -m pytest -q

test-slow: $(STAMP)
	MAVLINK20=1 $(PY) -m pytest -q -m slow

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

clean:
	rm -rf $(VENV) out
