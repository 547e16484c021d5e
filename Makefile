# TLI: the three commands of the README, plus helpers. Every target sets up what is missing first.
SHELL := /bin/bash
ENV := source scripts/env.sh &&
EXPERIMENTS ?=
ROUNDS ?= 30
# `make experiments RAY=local` (a Ray instance on this machine) or RAY=HEAD:6379 (a cluster)
RAY ?=
# pytest-xdist workers of `make test` (each on a block of ROS domains of its own; 0: in-process)
TEST_JOBS ?= 2

.PHONY: demo test experiments setup build clean lint

demo: setup
	$(ENV) tli_demo $(DEMO_ARGS)

test: setup
	$(ENV) python -m pytest tests -n $(TEST_JOBS) --dist worksteal $(PYTEST_ARGS)

experiments: setup
	$(ENV) tli_experiment $(EXPERIMENTS) --rounds $(ROUNDS) $(if $(RAY),--ray $(RAY)) $(EXPERIMENT_ARGS)

setup:
	@bash scripts/setup_env.sh

build: setup

lint: setup
	$(ENV) python -m ruff check src tests scripts

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log
