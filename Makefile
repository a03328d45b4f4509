# Two commands matter (README): `make sim` and `make test` (`make test-fast`: its in-process tier, while working). Both create .venv and build ros2_ws on
# first use; re-running only redoes what changed.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
REQ_STAMP := $(VENV)/.requirements.stamp
BUILD_STAMP := ros2_ws/install/.fish_build.stamp
SOURCES := $(shell find src -type f \( -name '*.py' -o -name '*.xml' -o -name '*.cfg' -o -name '*.npz' -o -name '*.pt' -o -name '*.yaml' -o -path '*/resource/*' \) -not -path '*/test/*' -not -path '*/__pycache__/*')
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
OUT ?= out

.PHONY: sim test test-fast build fdm ilc collect results bench clean

$(REQ_STAMP): requirements.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --disable-pip-version-check -q -r requirements.txt
	touch $@

$(BUILD_STAMP): $(REQ_STAMP) $(SOURCES)
	cd ros2_ws && ../$(VENV)/bin/colcon --log-base log build --base-paths src \
	  --build-base build --install-base install --event-handlers console_cohesion- summary+
	# the venv's python imports the installed fish_* packages (the start scripts, benches), as after sourcing
	ls -d $$PWD/ros2_ws/install/*/lib/python3*/site-packages > $$($(PY) -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/fish_ws.pth
	touch $@

build: $(BUILD_STAMP)

# The paper's "above the path" start with G-MPC on the learned-FDM simulation.
sim: build
	$(PY) ros2_ws/run_sim.py --controller gmpc --model fdm --start above --out $(OUT)/sim

# The whole suite, CI's command (.ci/run): lint, the in-process tier and the slow tier (tests marked integration:
# node processes, the start scripts, colcon builds, Ray; conftest.py marks them by the fixtures they use).
test: build
	$(VENV)/bin/ruff check --quiet .
	$(PY) -m pytest

# The in-process tier alone (no node processes; ~1 min): what to run while working. An in-process test that
# starts a node process fails (conftest.py, refuse_slow_processes).
test-fast: build
	$(VENV)/bin/ruff check --quiet .
	$(PY) -m pytest -m 'not integration and not slow'

# Regenerate docs/results.md (the paper's tables, reproduced with the ROS graph; ~30 min on 2 cores, plus 1-2.5 h
# for the three-robot section: `$(PY) ros2_ws/results.py --sections robots` alone, `--sections robots-loop`
# for its ROS-free part, ~10 min). EXECUTOR=ray runs the episodes on a Ray started here (loopback only),
# EXECUTOR=ray://HOST:PORT on a cluster (README, "Running a sweep on a cluster"); the doc is the same.
EXECUTOR ?= local
results: build
	$(PY) ros2_ws/results.py --out $(OUT)/results --doc docs/results.md --executor $(EXECUTOR)

# Every benchmark in bench/ (not bench/_*.py: shared code), each writing bench/results/<name>.json (not tests).
bench: build
	mkdir -p bench/results
	set -e; for b in $$(ls bench/*.py | grep -v '/_'); do echo "== $$b"; $(PY) $$b --json bench/results/$$(basename $$b .py).json; done

# Regenerate the shipped data set (reference plant, Sec. 4.1) and the FDM trained on it; ROBOT=slow|fast
# those of a robot variant (fish_fdm_sim.plant.ROBOTS, PLANT.md), named as fish_core.assets.for_robot names
# them: transitions_slow.npz, fdm_slow.pt.
ROBOT ?= default
FDM_DATA := src/fish_core/fish_core/data
ROBOT_SUFFIX := $(if $(filter default,$(ROBOT)),,_$(ROBOT))
fdm: $(REQ_STAMP)
	PYTHONPATH=src/fish_core:src/fish_fdm_sim $(PY) -m fish_fdm_sim.collect --robot $(ROBOT) \
	  --out $(FDM_DATA)/transitions$(ROBOT_SUFFIX).npz
	PYTHONPATH=src/fish_core $(PY) -m fish_core.fdm_train --data $(FDM_DATA)/transitions$(ROBOT_SUFFIX).npz \
	  --out $(FDM_DATA)/fdm$(ROBOT_SUFFIX).pt

# Regenerate the ILCs: G-MPC demonstrations (27 grid starts), BC (Table 3) and DAgger, once with Algorithm 1's
# look-ahead G-MPC as the expert and once with the contouring one (files *_contouring); ~15 min each. The G-MPC
# episodes run on EXECUTOR (as for results: local, ray, ray://HOST:PORT; a cluster's workers need `make build`).
ILC_EXPERT_COSTS := lookahead contouring
ilc: $(REQ_STAMP)
	set -e; for cost in $(ILC_EXPERT_COSTS); do \
	  PYTHONPATH=src/fish_core:src/fish_fdm_sim:src/fish_gmpc:src/fish_ilc:src/fish_bringup:src/fish_experiments \
	    $(PY) -m fish_experiments.ilc --executor $(EXECUTOR) --out-dir src/fish_ilc/fish_ilc/data --cost $$cost; done

# The data-collection chain on recorded topics: excitation -> rosbag2 -> data set -> FDM (docs/recording.md).
collect: build
	$(PY) ros2_ws/run_collect.py --steps 300 --seed 0 --out $(OUT)/collect

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log $(OUT)
