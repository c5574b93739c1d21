# prunefc: the two promised commands, `make demo` and `make test`, each set
# themselves up: a virtual environment in .venv, (re)installed whenever the
# packaging or any compiled source is newer than the last install.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
SOURCES := pyproject.toml setup.py $(wildcard cext/*.pyx cext/*.pxd cext/src/*.c cext/include/*.h \
           sim_bridge/*.pyx sim_bridge/*.pxd sim_bridge/csrc/*.c sim_bridge/csrc/*.h prunefc/*.pyx prunefc/*.pxd)

.PHONY: demo test test-all bench mcu-budget reproduce study clean setup

setup: $(STAMP)

$(STAMP): $(SOURCES)
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip setuptools wheel
	$(PY) -m pip install -q -e '.[dev,interop]'
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/prunefc demo

# one pytest worker per core (pytest-xdist); every test picks free ports and waits on conditions, so
# they run side by side; worksteal rebalances the long tests at the end
test: $(STAMP)
	$(PY) -m pytest -q -n auto --dist worksteal

test-all: $(STAMP)
	$(PY) -m pytest -q -n auto --dist worksteal -m ''

bench: $(STAMP)
	$(VENV)/bin/prunefc bench

mcu-budget: $(STAMP)
	$(VENV)/bin/prunefc mcu-budget

reproduce: $(STAMP)
	$(VENV)/bin/prunefc reproduce --out results

# the statistical comparison of docs/results.md (1,344 runs of 32 seeds; 35 min on one worker here):
# rows, summary and table in results/study, the figures in docs/figures
study: $(STAMP)
	$(VENV)/bin/prunefc study --seeds 32 --out results/study --figures docs/figures

clean:
	rm -rf build $(VENV) *.egg-info
	find . -name '*.so' -not -path './.venv/*' -delete
	rm -f cext/_*.c sim_bridge/_*.c prunefc/_*.c
