# Two commands do everything on a fresh machine (Python 3.11+):
#   make demo   - create .venv, install, and fly the follow-car mission (none vs pvtpp-m) in lockstep
#   make test   - create .venv, install, and run the test suite
#   make bench-demo - the e-LAE benchmark demo (pvtpp bench demo)
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
OUT    ?= out/demo
STAMP  := $(VENV)/.installed

.PHONY: demo bench-demo test test-slow lint bench clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e '.[all,dev]'
	touch $(STAMP)

demo: $(STAMP)
	MAVLINK20=1 $(VENV)/bin/mission demo --out $(OUT)

bench-demo: $(STAMP)
	MAVLINK20=1 $(VENV)/bin/pvtpp bench demo --out out/bench-demo

test: $(STAMP)
	MAVLINK20=1 $(PY) -m pytest -q

test-slow: $(STAMP)
	MAVLINK20=1 $(PY) -m pytest -q -m slow

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

clean:
	rm -rf $(VENV) out
