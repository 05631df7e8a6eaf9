# Two commands do everything on a fresh machine (Python 3.11+; `make test` also needs a Python 3.8):
#   make demo   - create .venv, install, and fly the follow-car mission (none vs pvtpp-m) in lockstep
#   make test   - create .venv, install, and run the test suite; then the onboard selection on
#                 Python 3.8 (JetPack 5's) in .venv38 with only `.[onboard]` (PY38=... picks the interpreter)
#   make bench-demo - the e-LAE benchmark demo (pvtpp bench demo)
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
OUT    ?= out/demo
STAMP  := $(VENV)/.installed
PY38   ?= $(shell pyenv root 2>/dev/null || echo $(HOME)/.pyenv)/versions/3.8.18/bin/python3.8
VENV38 ?= .venv38
STAMP38 := $(VENV38)/.installed

.PHONY: demo bench-demo test test-onboard test-slow lint bench clean bytecode

# The project's own modules compiled once per change, as pip does for installed packages: every
# simulator, companion and test process would otherwise compile them again at start-up (the
# machine may set PYTHONDONTWRITEBYTECODE, and an editable install writes no bytecode).
SOURCES := companion flight_sim missions pvtpp benchmarks tests

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e '.[all,dev]'
	touch $(STAMP)

$(STAMP38): pyproject.toml constraints.txt
	@test -x "$(PY38)" || { echo "make: no Python 3.8 at $(PY38) (the onboard tests need one: 'pyenv install 3.8.18', or make PY38=/path/to/python3.8)" >&2; exit 2; }
	$(PY38) -m venv $(VENV38)
	$(VENV38)/bin/python -m pip install --quiet -c constraints.txt -e '.[onboard]' 'pytest>=8'
	touch $(STAMP38)

bytecode: $(STAMP)
	$(PY) -m compileall -q -j 0 $(SOURCES) > /dev/null

demo: $(STAMP) bytecode
	MAVLINK20=1 $(VENV)/bin/mission demo --out $(OUT)

bench-demo: $(STAMP) bytecode
	MAVLINK20=1 $(VENV)/bin/pvtpp bench demo --out out/bench-demo

# pytest-xdist workers for the Python 3.11 suite: the tests that open sockets run on one of them,
# one after another (tests/conftest.py), the rest beside them; TEST_WORKERS=0 runs it serially
TEST_WORKERS ?= 2

test: $(STAMP) $(STAMP38) bytecode
	MAVLINK20=1 $(PY) -m pytest -q --durations=25 -n $(TEST_WORKERS)
	$(MAKE) --no-print-directory test-onboard

test-onboard: $(STAMP38)
	$(VENV38)/bin/python -m compileall -q $(SOURCES) > /dev/null
	MAVLINK20=1 $(VENV38)/bin/python -m pytest -q -p tests.onboard.selection

test-slow: $(STAMP) bytecode
	MAVLINK20=1 $(PY) -m pytest -q -m slow

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

clean:
	rm -rf $(VENV) $(VENV38) out
