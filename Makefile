# AV-GeN: every target does its own set-up on a fresh machine (`make setup` is idempotent).
SHELL := /bin/bash
RUN := tools/run

.PHONY: help setup build test lint format clean

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-10s %s\n", $$1, $$2}'

setup: ## create .venv, install pinned requirements, fix ROS CMake paths, colcon build
	@tools/setup.sh

build: setup ## alias of setup (colcon build runs as its last step)

lint: setup ## ruff over the whole tree
	@$(RUN) ruff check .
	@$(RUN) ruff format --check --quiet . || { echo "lint: files need 'make format'"; exit 1; }

format: setup ## apply ruff's formatter and safe fixes
	@$(RUN) ruff check --fix --quiet . ; $(RUN) ruff format --quiet .

test: lint ## lint + the whole fast pytest suite against the built workspace
	@$(RUN) python -m pytest

clean: ## remove build outputs (keeps .venv)
	rm -rf build install log .pytest_cache
