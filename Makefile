# The two commands of the README: `make demo` (the main job) and `make test` (the test suite).
# Each creates .venv and installs everything it needs on first use, apt packages included when
# run as root; CHOLMOD (scikit-sparse) is optional and falls back to SciPy when it cannot be had.

VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export LINSLAM_DATA ?= $(abspath ../shared/datasets)

.PHONY: demo test test-slow lint bench setup clean

$(STAMP): pyproject.toml Makefile
	@if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  if ! [ -e /usr/include/suitesparse/cholmod.h ] || ! dpkg -s libopenblas0-pthread >/dev/null 2>&1; then \
	    echo "[setup] apt-get install libsuitesparse-dev libopenblas0-pthread (CHOLMOD, and OpenBLAS for its supernodal factorizations)"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libsuitesparse-dev libopenblas0-pthread >/dev/null) \
	      || (DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libsuitesparse-dev >/dev/null \
	          && echo "[setup] OpenBLAS not installed: CHOLMOD uses the reference BLAS") \
	      || echo "[setup] could not install libsuitesparse-dev: the SciPy solver will be used"; \
	  fi; \
	else \
	  echo "[setup] not root or no apt-get: skipping libsuitesparse-dev (SciPy fallback unless it is already installed)"; \
	fi
	@test -x $(PY) || python3 -m venv $(VENV)
	@$(PY) -m pip install -q --upgrade pip
	@$(PY) -m pip install -q -e '.[dev,dask]'
	@if [ -e /usr/include/suitesparse/cholmod.h ]; then \
	  $(PY) -m pip install -q 'numpy<2.5' 'cython<3.1' setuptools wheel >/dev/null && \
	  $(PY) -m pip install -q --no-build-isolation 'scikit-sparse==0.4.16' \
	    && echo "[setup] CHOLMOD available (scikit-sparse 0.4.16)" \
	    || echo "[setup] scikit-sparse failed to build: the SciPy solver will be used"; \
	else echo "[setup] no SuiteSparse headers: the SciPy solver will be used"; fi
	@touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/linslam demo

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy
	$(PY) -m pytest

test-slow: $(STAMP)
	$(PY) -m pytest -m slow

bench: $(STAMP)
	$(PY) -m experiments.bench

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache .hypothesis
