# ddmr_formation_ros: one-command setup, run, test.
#   make run    install everything into .venv/ and run the default circle scenario
#   make test   install everything into .venv/ and run lint + tests

SHELL := /bin/bash
.DEFAULT_GOAL := help

PYTHON ?= python3
VENV ?= .venv
VENV_ABS := $(abspath $(VENV))
STAMP := $(VENV)/.ddmr-stamp
PIP := $(VENV)/bin/pip -q --disable-pip-version-check
# The local index configuration makes pip warn "Location ... is ignored" per package: drop those.
PIP_FILTER := 2> >(grep -v "is ignored: it is neither a file nor a directory" >&2)
PYTEST_TIMEOUT ?= 300
PYTEST_ARGS ?=
RUN_CMD ?= $(VENV)/bin/ddmr-formation launch --scenario circle
CMAKE ?= cmake
# The vendored interface packages PyPI has no wheel of, built into the venv by `make venv`.
TF2_MSGS_SRC := interfaces/tf2_msgs
TF2_MSGS_FILES := $(TF2_MSGS_SRC)/package.xml $(TF2_MSGS_SRC)/CMakeLists.txt $(wildcard $(TF2_MSGS_SRC)/msg/*.msg)
TF2_MSGS_BUILD := $(VENV)/build/tf2_msgs

# Every recipe sees these (ament_index_python finds packages through AMENT_PREFIX_PATH).
export AMENT_PREFIX_PATH := $(VENV_ABS)$(if $(AMENT_PREFIX_PATH),:$(AMENT_PREFIX_PATH))
ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export ROS_AUTOMATIC_DISCOVERY_RANGE
export PIP_DISABLE_PIP_VERSION_CHECK := 1

.PHONY: help venv run test lint bench build clean distclean

help:
	@echo "make run    - set up .venv and run the circle scenario (writes a bag under runs/)"
	@echo "make test   - set up .venv, ruff check, pytest"
	@echo "make lint   - ruff check"
	@echo "make bench  - ddmr-formation bench"
	@echo "make build  - colcon build into build/ install/ log/"
	@echo "make clean  - remove build products (keeps .venv; 'make distclean' removes it too)"

venv: $(STAMP)

$(STAMP): requirements.txt requirements-dev.txt constraints.txt setup.py setup.cfg package.xml $(TF2_MSGS_FILES)
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	@echo "Installing dependencies into $(VENV) (about 1-2 minutes the first time)"
	@$(PIP) install -c constraints.txt -r requirements.txt -r requirements-dev.txt $(PIP_FILTER)
	@$(PIP) install -c constraints.txt -e . $(PIP_FILTER)
	@# tf2_msgs (TFMessage for /tf, /tf_static) is no wheel on PyPI: generate and build it
	@# against the installed ros-jazzy wheels (C and Python type support, ~15 s) and install
	@# it into the venv like a wheel-installed interface package. Log: $(TF2_MSGS_BUILD)/build.log
	@echo "Building the vendored tf2_msgs interface into $(VENV)"
	@rm -rf $(TF2_MSGS_BUILD) && mkdir -p $(TF2_MSGS_BUILD)
	@( $(CMAKE) -S $(TF2_MSGS_SRC) -B $(TF2_MSGS_BUILD) -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF \
	    -DCMAKE_INSTALL_PREFIX=$(VENV_ABS) -DCMAKE_PREFIX_PATH=$(VENV_ABS) \
	    -DPython3_EXECUTABLE=$(VENV_ABS)/bin/python \
	  && $(CMAKE) --build $(TF2_MSGS_BUILD) -j 2 && $(CMAKE) --install $(TF2_MSGS_BUILD) \
	) > $(TF2_MSGS_BUILD)/build.log 2>&1 || { tail -n 40 $(TF2_MSGS_BUILD)/build.log; exit 1; }
	@$(VENV)/bin/python -c "from tf2_msgs.msg import TFMessage"
	@# An editable install does not install data_files, nor the executables where ros2 run
	@# looks: make the venv an ament prefix of the package (the ament index marker, package.xml
	@# and config/ linked from the source tree, lib/ddmr_formation_ros/<node> launchers).
	@$(VENV)/bin/python -m ddmr_formation_ros.ament_prefix $(VENV_ABS) $(CURDIR) > /dev/null
	@touch $(VENV)/COLCON_IGNORE
	@touch $@

run: $(STAMP)
	$(RUN_CMD)

lint: $(STAMP)
	$(VENV)/bin/ruff check .

test: lint
	$(VENV)/bin/pytest -q --timeout=$(PYTEST_TIMEOUT) $(PYTEST_ARGS) test

bench: $(STAMP)
	$(VENV)/bin/ddmr-formation bench

build: $(STAMP)
	$(VENV)/bin/colcon build --paths . --build-base build --install-base install

clean:
	rm -rf build install log .pytest_cache .ruff_cache .hypothesis *.egg-info
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -print0 | xargs -0 rm -rf

distclean: clean
	rm -rf $(VENV)
