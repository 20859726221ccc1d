# drdmp: one-command setup, demo and tests. See README.md.
#   make demo   create .venv, install everything, build the colcon workspace, run the main job
#   make test   the same setup (if needed), then the whole test suite
SHELL := /bin/bash
.DEFAULT_GOAL := demo

PYTHON ?= python3
VENV   := $(CURDIR)/.venv
PY     := $(VENV)/bin/python
WS     := $(CURDIR)/ros2_ws

# ROS 2 environment for everything run from here (docs/setup.md explains each variable).
export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export AMENT_PREFIX_PATH := $(WS)/install/drdmp_ros:$(WS)/install/drdmp_core:$(VENV)$(if $(AMENT_PREFIX_PATH),:$(AMENT_PREFIX_PATH))

.PHONY: setup venv workspace demo test lint bench results clean

# --- environment -------------------------------------------------------------------------------
$(VENV)/.installed: pyproject.toml constraints.txt
	@$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), "drdmp needs Python >= 3.11, found " + sys.version.split()[0]'
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e '.[ros,dev]'
	$(PY) -m drdmp_ros._env --write-activate $(VENV)
	@touch $@

venv: $(VENV)/.installed

$(WS)/install/.built: $(VENV)/.installed $(shell find $(WS)/src -name package.xml -o -name setup.py -o -name setup.cfg 2>/dev/null)
	cd $(WS) && $(VENV)/bin/colcon build --event-handlers console_direct- desktop_notification- 2>&1 | tail -n 3
	@touch $@

workspace: $(WS)/install/.built

setup: venv workspace

# --- main job and tests -------------------------------------------------------------------------
demo: setup
	$(VENV)/bin/drdmp demo

test: setup
	$(PY) -m pytest

lint: venv
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(WS)/build $(WS)/install $(WS)/log
