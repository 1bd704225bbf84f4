# trailer-twin: every target installs what it needs into .venv on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export OMP_NUM_THREADS ?= 1
export MKL_NUM_THREADS ?= 1
# DDS (ROS 2 over Cyclone DDS) stays on loopback here unless you set your own CYCLONEDDS_URI (docs/ros2.md)
export CYCLONEDDS_URI ?= file://$(CURDIR)/ros2wire/resources/cyclonedds-loopback.xml

.PHONY: install demo test test-fast lint datagen train evaluate bench clean

install: $(STAMP)

$(STAMP): pyproject.toml
	@echo "install: the project and its dependencies (pyproject.toml: the ML, physics, optimisation, DDS and ROS 2 packages, the test tools) into $(VENV); the first time takes about 2-4 minutes"
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test,ray,ros2]"
	touch $(STAMP)

demo: install
	$(BIN)/python -m nav run scenarios/demo.toml --out runs/demo

# the suite runs in a network namespace holding only loopback where the machine allows one (root)
test: install lint
	tests/loopback_netns.sh $(BIN)/python -m pytest -q --durations=20 tests

test-fast: install
	tests/loopback_netns.sh $(BIN)/python -m pytest -q --durations=20 -m "not slow" tests

lint: install  # all four run; the target fails if any of them fails (vulture: dead code)
	rc=0; $(BIN)/ruff check . || rc=1; $(BIN)/ruff format --check . || rc=1; $(BIN)/mypy || rc=1; $(BIN)/vulture || rc=1; exit $$rc

datagen: install
	$(BIN)/python -m datagen --out data/rollouts.h5 --trajectories 40 --steps 1500 \
	    --trailers platform_trolley,flight_case --payloads 0,5,10,15,20 --seed 0 --workers 2 --overwrite

train: install
	$(BIN)/python -m training --data data/rollouts.h5 --out models/nominal --overwrite

evaluate: install
	$(BIN)/python -m experiments --model models/nominal --out reports

bench: install
	tests/loopback_netns.sh $(BIN)/python -m benchmarks --out reports/bench.json

clean:
	rm -rf runs reports build .pytest_cache
