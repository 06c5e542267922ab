# Two set-up commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: demo test docs browser lint bench clean constraints

# As root on Debian/Ubuntu (a fresh CI machine) the missing system packages are installed, with retries
# (the mirrors are sometimes briefly unreachable); otherwise the recipe prints what to install and stops.
APT_INSTALL = export DEBIAN_FRONTEND=noninteractive; ok=; \
	for try in 1 2 3; do \
	    if apt-get update -qq && apt-get install -y -qq $(1); then ok=1; break; fi; \
	    [ $$try = 3 ] || sleep $(APT_RETRY_WAIT); \
	done; [ -n "$$ok" ]
APT_RETRY_WAIT ?= 20
CAN_APT = [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1

$(BIN)/python:
	@$(PYTHON) -c 'import ensurepip, venv' 2>/dev/null || { \
	    if $(CAN_APT); then \
	        echo "installing python3-venv (apt-get) ..." >&2; $(call APT_INSTALL,python3-venv); \
	    else \
	        echo "make: $(PYTHON) cannot create a virtual environment: sudo apt-get install python3-venv" >&2; \
	        exit 1; \
	    fi; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# The exact tested versions (constraints.txt) within the ranges pyproject.toml declares.
EXTRAS := cluster,live,graphs,physics,test,docs
$(STAMP): pyproject.toml constraints.txt | $(BIN)/python
	@echo "installing unimarch and its tested dependencies into $(VENV) (about 0.8 GB; a few minutes on a new machine) ..." >&2
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[$(EXTRAS)]'
	touch $(STAMP)

# constraints.txt anew from the environment the tests passed in (everything but unimarch itself)
constraints: $(STAMP)
	{ sed -n '/^#/p' constraints.txt; $(BIN)/python -m pip list --format=freeze --exclude-editable | grep -viE '^(unimarch|pip|setuptools|wheel)=='; } \
	    > constraints.txt.tmp && mv constraints.txt.tmp constraints.txt

demo: $(STAMP)
	$(BIN)/unimarch reproduce --out results/reproduction --force

# Headless Chromium for the report-in-a-browser tests (tests/viz/test_report.py); UNIMARCH_CHROMIUM names
# another binary, UNIMARCH_SKIP_BROWSER=1 skips those tests (pytest then lists them as skipped).
browser:
	@if [ -n "$$UNIMARCH_CHROMIUM" ]; then \
	    [ -x "$$UNIMARCH_CHROMIUM" ] || { \
	        echo "make: UNIMARCH_CHROMIUM=$$UNIMARCH_CHROMIUM is not an executable file" >&2; exit 1; }; \
	elif command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1; then :; \
	elif [ "$$UNIMARCH_SKIP_BROWSER" = 1 ]; then :; \
	elif $(CAN_APT); then \
	    echo "installing headless Chromium for the report tests (apt-get install chromium) ..." >&2; \
	    $(call APT_INSTALL,chromium) && command -v chromium >/dev/null 2>&1 || { \
	        echo "make: apt-get could not install chromium; install it and run make test again" >&2; exit 1; }; \
	else \
	    echo "make: headless Chromium is needed for the report tests: sudo apt-get install chromium" \
	         "(or set UNIMARCH_CHROMIUM=/path/to/chromium)" >&2; \
	    exit 1; \
	fi

# Both cores: pytest-xdist, one file per worker at a time (module fixtures such as a live run are shared by
# the tests of their file), the files in the order tests/conftest.py gives (longest first, not xdist's
# reordering by number of tests). TEST_WORKERS=1 runs serially.
TEST_WORKERS ?= 2
# ruff first (lint and format): an error fails in seconds, before the suite's minutes (`ruff format src tests`
# mends a format error). Then the numba kernels that the suite and the gallery call, each compiled once, on both
# cores (tests/warm_kernels.py; seconds on a warm cache), not again by every process that needs one. The
# documentation site is built by the suite's first test (tests/test_docs.py, which then reads it:
# UNIMARCH_DOCS_BUILD names the build, `make docs`), on one worker while the other tests.
test: browser $(STAMP)
	$(BIN)/ruff check src tests
	$(BIN)/ruff format --check src tests
	$(BIN)/python -m tests.warm_kernels $(TEST_WORKERS)
	UNIMARCH_DOCS_BUILD='$(MAKE) --no-print-directory docs' \
	    $(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder

# The documentation site (docs/conf.py) into docs/_build/html: warnings are errors, every warning is
# listed (--keep-going), the gallery's examples run (sphinx-gallery's timings: sg_execution_times.html).
# Nothing is downloaded. MPLBACKEND: figures are drawn without a display.
docs: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m sphinx -b html -W --keep-going -q docs docs/_build/html

lint: $(STAMP)
	$(BIN)/ruff check src tests
	$(BIN)/ruff format --check src tests

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py
	$(BIN)/python benchmarks/live_bench.py
	$(BIN)/python benchmarks/physics_bench.py

clean:
	rm -rf $(VENV) results build dist *.egg-info src/*.egg-info docs/_build docs/auto_examples docs/api/generated \
	    docs/api/backreferences docs/api/unimarch.rst docs/sg_execution_times.rst
