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

$(STAMP): requirements.txt requirements-dev.txt constraints.txt setup.py setup.cfg package.xml
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	@echo "Installing dependencies into $(VENV) (about 1-2 minutes the first time)"
	@$(PIP) install -c constraints.txt -r requirements.txt -r requirements-dev.txt $(PIP_FILTER)
	@$(PIP) install -c constraints.txt -e . $(PIP_FILTER)
	@# An editable install does not install data_files: expose the ament index marker,
	@# package.xml and config/ from the source tree, so get_package_share_directory() works.
	@mkdir -p $(VENV)/share/ament_index/resource_index/packages $(VENV)/share/ddmr_formation_ros
	@touch $(VENV)/share/ament_index/resource_index/packages/ddmr_formation_ros
	@ln -sfn $(CURDIR)/package.xml $(VENV)/share/ddmr_formation_ros/package.xml
	@ln -sfn $(CURDIR)/config $(VENV)/share/ddmr_formation_ros/config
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
