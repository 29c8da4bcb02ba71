# lieskill — set-up, checks and the embedded example.
#   make demo   create the virtualenv, install, run the swipe example end to end
#   make test   install, run ruff + mypy --strict, then the whole test suite
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
PIP := $(BIN)/python -m pip
STAMP := $(VENV)/.installed
export PIP_CONSTRAINT := $(CURDIR)/constraints.txt
export LIESKILL_DATA ?= $(abspath $(CURDIR)/../shared/data)

.PHONY: install sysdeps check test test-fast demo bench bench-quick clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(PIP) install --disable-pip-version-check -q torch==2.13.0
	$(PIP) install --disable-pip-version-check -q -e '.[dev,bench,ray,sim]'
	touch $(STAMP)

install: $(STAMP)

# Debian packages the tests use: Chromium renders the HTML reports headless, and a
# C compiler builds the fused single-query kernel (lieskill.skill.native).
# Installed when running as root (CI, the project's machines); elsewhere the
# tests that need them say they skipped and why.
sysdeps:
	@missing=""; command -v chromium >/dev/null 2>&1 || missing="chromium"; \
	command -v cc >/dev/null 2>&1 || missing="$$missing gcc libc6-dev"; \
	if [ -z "$$missing" ]; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "installing Debian packages:$$missing"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing >/dev/null; \
	else echo "note: not root, missing$$missing: the tests that need them will skip"; fi

check: install
	$(BIN)/ruff check src tests bench
	$(BIN)/mypy --strict src

test: check sysdeps
	$(BIN)/python -m pytest -n 2 --dist loadgroup

test-fast: install
	$(BIN)/python -m pytest -n 2 --dist loadgroup -m 'not slow'

demo: install
	$(BIN)/lieskill demo --example swipe --out demo-workspace

bench: install
	$(BIN)/python bench/query_latency.py
	$(BIN)/python bench/lasa.py --shapes all --jobs 2
	$(BIN)/python bench/pouring.py

bench-quick: install
	$(BIN)/python bench/lasa.py --quick
	$(BIN)/python bench/pouring.py --quick

clean:
	rm -rf $(VENV) demo-workspace .pytest_cache .mypy_cache .ruff_cache
