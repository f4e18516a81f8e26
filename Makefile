# rotpend_ros: `make demo` and `make test` each create or refresh the virtual environment first.
PYTHON ?= python3
VENV := .venv
WS := .ws
BIN := $(VENV)/bin
PLANT ?= furuta
VIA ?= sim
DEMO_ARGS ?=

export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp

.PHONY: venv build demo test test-fast lint bench clean montecarlo

# The stamp depends on requirements.txt, so a changed pin refreshes the environment.
$(VENV)/.stamp: requirements.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	touch $(VENV)/COLCON_IGNORE
	$(BIN)/pip install --quiet --disable-pip-version-check -r requirements.txt
	touch $@

venv: $(VENV)/.stamp

# colcon builds the package exactly as in a ROS 2 workspace; executables land in
# $(WS)/install/rotpend_ros/lib/rotpend_ros (what `ros2 run` starts).
build: venv
	mkdir -p $(WS) && touch $(WS)/COLCON_IGNORE
	PATH=$(CURDIR)/$(BIN):$$PATH $(BIN)/colcon --log-base $(WS)/log build \
	  --base-paths . --build-base $(WS)/build --install-base $(WS)/install \
	  --event-handlers console_direct- >/dev/null

demo: build
	$(BIN)/python -m rotpend_ros.tools.demo --install $(WS)/install --plant $(PLANT) \
	  --via $(VIA) --plot out/demo_$(PLANT)_$(VIA).png $(DEMO_ARGS)

test: venv
	$(BIN)/python -m pytest -q test

# Core only: no ROS processes, no real-time links, no child processes (markers: setup.cfg).
test-fast: venv
	$(BIN)/python -m pytest -q test -m 'not dds and not hil and not netns and not process and not slow'

lint: venv
	$(BIN)/flake8 rotpend_ros test setup.py

bench: venv
	$(BIN)/python -m rotpend_ros.tools.bench_wire

clean:
	rm -rf $(WS) out

montecarlo: venv
	$(BIN)/python -m rotpend_ros.tools.montecarlo --draws 50
