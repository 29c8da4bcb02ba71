# lieskill — set-up, checks and the embedded example.
#   make demo   create the virtualenv, install, run the swipe example end to end
#   make test   install, run ruff + mypy --strict, then the whole test suite
#   make ros    ROS 1 (Debian's packages) and .venv-ros, the Python that runs the ROS node
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
PIP := $(BIN)/python -m pip
STAMP := $(VENV)/.installed
ROS_VENV ?= .venv-ros
ROS_STAMP := $(ROS_VENV)/.installed
ROS_DEBS := ros-core python3-rospy python3-tf2-ros python3-std-srvs python3-geometry-msgs python3-venv
export PIP_CONSTRAINT := $(CURDIR)/constraints.txt
export LIESKILL_DATA ?= $(abspath $(CURDIR)/../shared/data)

.PHONY: install sysdeps ros rosdeps check test test-fast demo bench bench-quick clean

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

# ROS 1 for `lieskill serve --ros`: Debian ships it for Debian's own Python only, so the
# node runs in .venv-ros, a virtualenv of /usr/bin/python3 made with --system-site-packages
# (it sees rospy, tf2_ros and the message packages) holding torch (the CPU wheel of
# constraints.txt) and lieskill (editable). Installed when running as root, like sysdeps;
# elsewhere the ROS integration tests say they skipped and why.
rosdeps:
	@missing=""; for p in $(ROS_DEBS); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q 'ok installed' || missing="$$missing $$p"; done; \
	if [ -z "$$missing" ]; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "installing Debian packages:$$missing"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $$missing >/dev/null; \
	else echo "note: not root, missing$$missing: the ROS tests will skip"; fi

$(ROS_STAMP): pyproject.toml constraints.txt
	test -x $(ROS_VENV)/bin/python || /usr/bin/python3 -m venv --system-site-packages $(ROS_VENV)
	$(ROS_VENV)/bin/python -m pip install --disable-pip-version-check -q torch==2.13.0
	$(ROS_VENV)/bin/python -m pip install --disable-pip-version-check -q -e .
	touch $(ROS_STAMP)

ros: rosdeps
	@if /usr/bin/python3 -c 'import rospy, tf2_ros, ensurepip' 2>/dev/null; then \
	  $(MAKE) --no-print-directory $(ROS_STAMP); \
	else echo "note: /usr/bin/python3 has no ROS 1 (make ros as root installs it): the ROS tests will skip"; fi

check: install
	$(BIN)/ruff check src tests bench
	$(BIN)/mypy --strict src

# the ROS tests (marked ros, each with its own timeout) run in .venv-ros's Python; once
# it is installed they must run: LIESKILL_REQUIRE_ROS turns their skip into a failure
test: check sysdeps ros
	@if [ -f $(ROS_STAMP) ]; then export LIESKILL_ROS_PYTHON="$(CURDIR)/$(ROS_VENV)/bin/python" LIESKILL_REQUIRE_ROS=1; fi; \
	$(BIN)/python -m pytest -n 2 --dist loadgroup --durations=30

test-fast: install
	$(BIN)/python -m pytest -n 2 --dist loadgroup -m 'not slow'

demo: install
	$(BIN)/lieskill demo --example swipe --out demo-workspace

bench: install
	$(BIN)/python bench/query_latency.py
	$(BIN)/python bench/lasa.py --ef --max-seconds 240 --jobs 2
	$(BIN)/python bench/lasa.py --group so3 --ef --max-seconds 240 --jobs 2
	$(BIN)/python bench/pouring.py --max-seconds 300

bench-quick: install
	$(BIN)/python bench/lasa.py --quick
	$(BIN)/python bench/pouring.py --quick

clean:
	rm -rf $(VENV) $(ROS_VENV) demo-workspace .pytest_cache .mypy_cache .ruff_cache
