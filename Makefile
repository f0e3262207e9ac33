# AV-GeN: every target does its own set-up on a fresh machine (`make setup` is idempotent).
SHELL := /bin/bash
RUN := tools/run
# Test workers (pytest-xdist): one per core of the 2-core machines this targets. Each test file runs
# whole on one worker (module fixtures are built once); TEST_WORKERS=0 runs in this process. Files go
# out in conftest's order, longest first (xdist's default sends the files with the most tests first,
# which left the one-test smoke training, a third of the suite, to run alone at the end).
TEST_WORKERS ?= 2
PYTEST := $(RUN) python -m pytest $(if $(filter 0,$(TEST_WORKERS)),,-n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder)

.PHONY: help setup build test test-slow test-faults demo benchmark lint format clean

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-11s %s\n", $$1, $$2}'

setup: ## create .venv, install pinned requirements, fix ROS CMake paths, colcon build
	@tools/setup.sh

build: setup ## alias of setup (colcon build runs as its last step)

lint: setup ## ruff over the whole tree
	@$(RUN) ruff check .
	@$(RUN) ruff format --check --quiet . || { echo "lint: files need 'make format'"; exit 1; }

format: setup ## apply ruff's formatter and safe fixes
	@$(RUN) ruff check --fix --quiet . ; $(RUN) ruff format --quiet .

test: lint ## lint + the whole fast pytest suite against the built workspace, on TEST_WORKERS (2) workers
	@$(PYTEST) --durations=15

test-slow: setup ## the slow tests only (long training and benchmark checks)
	@$(PYTEST) --run-slow -m slow

test-faults: setup ## the long fault-injection tests only (marked faults: SIGKILLed training runs and nodes, resumed)
	@$(PYTEST) --run-faults -m faults

demo: setup ## the ROS node graph (lifecycle nodes, FindSound goals) on 5 test episodes with unheard sounds (shipped av_gen); pictures in runs/demo
	@$(RUN) ros2 run avgen_bringup stack --episodes 5 --split test_unheard --checkpoint av_gen --out runs/demo

benchmark: setup ## every benchmark, JSON into runs/benchmarks/ (simulator, training throughput, the network alone, closed loop; compiled kernels beside the reference path)
	@mkdir -p runs/benchmarks
	@$(RUN) ros2 run avgen_sim benchmark > runs/benchmarks/sim.json && cat runs/benchmarks/sim.json
	@$(RUN) ros2 run avgen_policy benchmark --weights shipped --nproc 1 > runs/benchmarks/policy_nproc1.json && cat runs/benchmarks/policy_nproc1.json
	@$(RUN) ros2 run avgen_policy benchmark --weights shipped --nproc 2 > runs/benchmarks/policy.json && cat runs/benchmarks/policy.json
	@$(RUN) ros2 run avgen_policy network_benchmark > runs/benchmarks/network.json && cat runs/benchmarks/network.json
	@$(RUN) ros2 run avgen_bringup benchmark --checkpoint av_wan --json runs/benchmarks/loop.json > /dev/null
	@cat runs/benchmarks/loop.json

clean: ## remove build outputs (keeps .venv)
	rm -rf build install log .pytest_cache
