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

.PHONY: venv build demo test test-fast lint bench clean montecarlo score record firmware \
	firmware-deps faults soak stress kill two-hosts docs startup bench-rig bench-live bench-rigs

# The stamp depends on requirements.txt, so a changed pin refreshes the environment.
$(VENV)/.stamp: requirements.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	touch $(VENV)/COLCON_IGNORE
	$(BIN)/pip install --quiet --disable-pip-version-check -r requirements.txt
	touch $@

venv: $(VENV)/.stamp

# colcon builds the package exactly as in a ROS 2 workspace; executables land in
# $(WS)/install/rotpend_ros/lib/rotpend_ros (what `ros2 run` starts); the install step compiles
# the numba kernels into the installed tree's cache (setup.py), as a user's colcon build does.
build: venv
	mkdir -p $(WS) && touch $(WS)/COLCON_IGNORE
	PATH=$(CURDIR)/$(BIN):$$PATH $(BIN)/colcon --log-base $(WS)/log build \
	  --base-paths . --build-base $(WS)/build --install-base $(WS)/install \
	  --event-handlers console_direct- >/dev/null
	# the default controller's swing-up plan and robust gains, cached now, not at a node's start
	cd $(WS) && PYTHONPATH=$$(ls -d $(CURDIR)/$(WS)/install/rotpend_ros/lib/python3*/site-packages) \
	  $(CURDIR)/$(BIN)/python -P -c 'from rotpend_ros.core.config import RigConfig; \
	  from rotpend_ros.core.node_forms import node_controller; \
	  node_controller(RigConfig.from_file("$(CURDIR)/config/furuta.yaml"))'

demo: build
	$(BIN)/python -m rotpend_ros.benchmarks.demo --install $(WS)/install --plant $(PLANT) \
	  --via $(VIA) --plot out/demo_$(PLANT)_$(VIA).png --results doc/results $(DEMO_ARGS)

# The tiers (test/conftest.py: every test has exactly one): the pure ones (unit, slow) and the
# processes that keep no real-time loop (process) on both cores (pytest-xdist; loadscope keeps
# a module's tests on one worker, so its module fixtures are computed once), niced to 19; the
# real-time tiers (hil, dds, netns) at the same time at normal priority, one test at a time:
# the scheduler gives them the CPU they need the moment they wake (their device and I/O
# threads run SCHED_FIFO where permitted), and the parallel phase takes what they leave.
# Each phase has its own DDS domains (conftest: a band per pytest process) and temporary
# directory. Both use the colcon install tree of `make build` (ROTPEND_TEST_INSTALL). The
# firmware tests build the reference firmware and run it under simavr: firmware-deps installs
# the Debian toolchain first if it is missing (a no-op otherwise).
PYTEST := $(BIN)/python -m pytest -q test
TEST_ENV := ROTPEND_TEST_INSTALL=$(CURDIR)/$(WS)/install
# Both phases run to the end whatever the other gives; the parallel phase's output follows the
# real-time phase's; the exit status is non-zero if either failed.
test: build firmware-deps
	@status=0; \
	( $(TEST_ENV) nice -n 19 $(PYTEST) -n 2 --dist loadscope -m 'unit or slow or process' \
	  --durations=10 -p no:cacheprovider --basetemp=$(CURDIR)/$(WS)/tmp-parallel \
	  > $(WS)/parallel.log 2>&1; echo $$? > $(WS)/parallel.rc ) & \
	$(TEST_ENV) $(PYTEST) -m 'hil or dds or netns' --durations=15 \
	  --basetemp=$(CURDIR)/$(WS)/tmp-realtime || status=1; \
	wait; echo '--- the parallel phase (unit, slow, process):'; cat $(WS)/parallel.log; \
	[ "$$(cat $(WS)/parallel.rc)" = 0 ] || status=1; \
	exit $$status

# The unit tier on both cores: the pure core, no process started (the tier's guard fails any).
test-fast: venv
	$(PYTEST) -n 2 --dist loadscope -m unit

lint: venv
	$(BIN)/flake8 rotpend_ros test launch setup.py

# The documentation (doc/: Sphinx + MyST, rosdoc2 layout) as HTML in build/doc; warnings are
# errors. The parameter table and the API pages are generated from rotpend_ros.core.
docs: venv
	$(BIN)/sphinx-build -W --keep-going -b html doc build/doc

# Real-time figures of every loop against a bare rclpy baseline, and the core
# (rotpend_ros/benchmarks/bench.py): a table, out/bench.json, out/bench.png and the generated
# page doc/results/bench.md. BENCH_ARGS=--quick is what CI runs (test_bench).
BENCH_ARGS ?=
bench: build
	$(BIN)/python -m rotpend_ros.benchmarks.bench --install $(WS)/install --results doc/results \
	  $(BENCH_ARGS)

# ros2 run to each node's first sample (warm), a fresh colcon build's first start, and 10
# autostart starts with the board late (benchmarks/startup.py).
startup: build
	$(BIN)/python -m rotpend_ros.benchmarks.startup --install $(WS)/install --results doc/results \
	  --fresh-build --late-board 10 $(STARTUP_ARGS)

# driver.io thread against process in one run (rotpend_ros/benchmarks/bench_rig.py): at 1 kHz
# over serial, samples on time at the device, software gaps over 3 periods, the rig process's
# and driver_node's CPU; the page doc/results/bench_rig.md. Measures only below a load
# average of 1.5 (BENCH_RIG_ARGS=--force measures anyway).
BENCH_RIG_ARGS ?=
bench-rig: build
	mkdir -p out
	$(BIN)/python -m rotpend_ros.benchmarks.bench_rig --results doc/results \
	  --json out/bench_rig.json $(BENCH_RIG_ARGS)

# The rig's loop with and without the live view beside it (rotpend_ros/benchmarks/bench_live.py):
# samples on time, round trips, CPU per process (live's at 500 Hz), a viewer's received rate;
# a table, out/bench_live.json and the page doc/results/bench_live.md (BENCH_LIVE_ARGS=--quick).
BENCH_LIVE_ARGS ?=
bench-live: build
	$(BIN)/python -m rotpend_ros.benchmarks.bench_live --install $(WS)/install --results doc/results \
	  $(BENCH_LIVE_ARGS)

# Simulated rigs per host at 500 Hz (rotpend_ros/benchmarks/bench_rigs_per_host.py): N = 1, 2, 4 ...
# a process per node and all in one rigs_node, each up to its first N below 99.9 % on time; the
# page doc/results/bench_rigs_per_host.md. Measures only below a load average of 1.5
# (BENCH_RIGS_ARGS=--force measures anyway; --mode processes|one_process for one mode).
BENCH_RIGS_ARGS ?=
bench-rigs: build
	$(BIN)/python -m rotpend_ros.benchmarks.bench_rigs_per_host --install $(WS)/install \
	  --results doc/results $(BENCH_RIGS_ARGS)

# `make record OUT=run.mcap DURATION=30` (DURATION empty: until Ctrl-C); ROS_DOMAIN_ID and
# RECORD_ARGS (e.g. "--topics extra --ros-args -r __ns:=/rig1") as for the nodes.
OUT ?= out/run.mcap
DURATION ?=
RECORD_ARGS ?=
record: venv
	$(BIN)/python -m rotpend_ros.tools.record --out $(OUT) --overwrite \
	  $(if $(DURATION),--duration $(DURATION)) $(RECORD_ARGS)

clean:
	rm -rf $(WS) out

MC_ARGS ?=
montecarlo: venv
	$(BIN)/python -m rotpend_ros.tools.montecarlo --draws 50 $(MC_ARGS)

# The controller benchmark: every controller on each rig, nominal and robustness table, also
# as the generated page doc/results/score.md
# (SCORE_ARGS, e.g. "--draws 100 --controller energy_lqr --controller smooth").
SCORE_ARGS ?=
score: venv
	$(BIN)/python -m rotpend_ros.tools.score --results doc/results $(SCORE_ARGS)

# The fault campaign (rotpend_ros/campaigns/faults.py): emulator + driver + controller over
# FAULTS_VIA, every fault kind FAULTS_PER_KIND times at seeded instants; the table per kind and
# out/faults.json. Exit 1 on any violation or missed zero. Run it on a quiet machine.
FAULTS_PER_KIND ?= 20
FAULTS_SEED ?= 0
FAULTS_VIA ?= serial
FAULTS_ARGS ?=
faults: venv
	mkdir -p out
	$(BIN)/python -m rotpend_ros.campaigns.faults --per-kind $(FAULTS_PER_KIND) --seed $(FAULTS_SEED) \
	  --via $(FAULTS_VIA) --json out/faults.json $(FAULTS_ARGS)

# The soak (rotpend_ros/campaigns/soak.py): emulator + driver + controller over serial, balancing,
# a seeded tap on the pendulum every 10-20 s and a swing-up restart every 3 min, for SOAK_S s;
# one JSON line (also out/soak.json) and out/soak.png. Run it on a quiet machine.
SOAK_S ?= 1800
SOAK_SEED ?= 0
soak: venv
	mkdir -p out
	$(BIN)/python -m rotpend_ros.campaigns.soak --duration $(SOAK_S) --seed $(SOAK_SEED) \
	  --json out/soak.json --plot out/soak.png

# The stress run (rotpend_ros/campaigns/stress.py): emulator + driver + controller balancing over
# each link in turn for STRESS_S s, with a CPU hog per core and a DDS participant joining and
# leaving every second; device-side gaps longer than 3 samples (goal: 0). STRESS_RT=all|driver|
# none (SCHED_FIFO for the driver's I/O thread and the controller). Run it on a quiet machine.
STRESS_S ?= 300
STRESS_RT ?= all
STRESS_ARGS ?=
stress: venv
	mkdir -p out
	$(BIN)/python -m rotpend_ros.campaigns.stress --duration $(STRESS_S) --rt $(STRESS_RT) \
	  --json out/stress.json --results doc/results $(STRESS_ARGS)

# SIGKILL safety (rotpend_ros/campaigns/kill.py): driver_node and the rig process (driver.io
# process) each SIGKILLed KILL_TRIALS times while balancing; the zero at the device and
# driver_node's report of a dead rig against their bounds; a page in doc/results.
KILL_TRIALS ?= 20
KILL_ARGS ?=
kill: build
	$(BIN)/python -m rotpend_ros.campaigns.kill --trials $(KILL_TRIALS) --results doc/results \
	  $(KILL_ARGS)

# Two hosts over DDS (rotpend_ros/campaigns/two_hosts.py; root): the emulator + driver in
# one network namespace, the controller in another, joined by a veth pair the run makes and
# removes; balance on one host, across the link, and a 200 ms link outage.
TWO_HOSTS_ARGS ?=
two-hosts: venv
	mkdir -p out
	$(BIN)/python -m rotpend_ros.campaigns.two_hosts --json out/two_hosts.json $(TWO_HOSTS_ARGS)

# Reference firmware (firmware/, not installed by colcon): the AVR toolchain and the simulator
# for the firmware-in-the-loop tests come from Debian; firmware-deps installs what is missing.
FIRMWARE_DEBS := gcc-avr avr-libc binutils-avr simavr libsimavr-dev libsimavrparts1
FIRMWARE_BUILD := $(CURDIR)/build/firmware
SUDO := $(shell test "$$(id -u)" = 0 || echo sudo)

firmware-deps:
	@missing=$$(for p in $(FIRMWARE_DEBS); do \
	  dpkg-query -W -f='$${Status}\n' $$p 2>/dev/null | grep -q 'install ok installed' || \
	  echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "installing $$missing"; \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $$missing >/dev/null; \
	fi

firmware: firmware-deps
	$(MAKE) -C firmware BUILD=$(FIRMWARE_BUILD)
