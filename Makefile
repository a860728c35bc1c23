# segue: one-command setup, build, test, demo and benchmarks on Debian 12/13.
#   make demo    install dependencies, build, run an exploration on the embedded world
#   make test    install dependencies, build, run lint + gtest + pytest + rostest
#   make eval    build, run the paper's Tables I-III (hours), regenerate docs/results.md
#                (EVAL_ARGS="--quick" for a smoke run, "--resume" to continue an interrupted one)
SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
# Debian's python3 (ROS, torch, numpy live there), never a pyenv/venv python first on PATH.
export PATH := /usr/bin:/bin:/usr/sbin:/sbin:$(PATH)
export PYTHONDONTWRITEBYTECODE := 1

ROOT  := $(CURDIR)
BUILD := $(ROOT)/.build
WS    := $(BUILD)/ws
JOBS  ?= $(shell nproc)
CMAKE_ARGS := -DPYTHON_EXECUTABLE=/usr/bin/python3 -DCMAKE_BUILD_TYPE=Release -DCATKIN_ENABLE_TESTING=ON
ENV := source $(WS)/devel/setup.bash && export ROS_HOME=$(BUILD)/ros_home &&

.PHONY: all setup build test demo bench eval lint typecheck clean

all: build

setup:
	@bash scripts/setup_deps.sh

$(WS)/src/segue:
	@mkdir -p $(WS)/src
	@ln -sfn $(ROOT) $(WS)/src/segue

build: setup $(WS)/src/segue
	@echo "== building segue in $(WS) (catkin_make -j$(JOBS))"
	@cd $(WS) && catkin_make $(CMAKE_ARGS) -j$(JOBS) > $(BUILD)/build.log 2>&1 \
	  || { tail -n 60 $(BUILD)/build.log; echo "BUILD FAILED (full log: $(BUILD)/build.log)"; exit 1; }
	@echo "== build ok"

lint: setup
	@$(BUILD)/tools/bin/ruff check segue scripts test bench

# mypy on segue/ (tiers and known errors: [tool.mypy] in pyproject.toml); no build needed
typecheck: setup
	@bash scripts/typecheck.sh

test: build
	@$(ENV) bash scripts/run_tests.sh $(WS)

demo: build
	@$(ENV) bash scripts/demo.sh

bench: build
	@$(ENV) bash scripts/run_benchmarks.sh

EVAL_ARGS ?=
eval: build
	@$(ENV) cd $(BUILD) && python3 -m segue.eval $(EVAL_ARGS)

clean:
	rm -rf $(BUILD)
