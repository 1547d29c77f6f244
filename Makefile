# dmpwalk: `make demo` and `make test` set everything up from a fresh clone and run.
#
#   make demo    build everything, create the Python environment, run the main job headless
#   make test    the same set-up, then lint and every Rust and Python test (what CI runs)
#   make bench   criterion benchmarks          make bench-hil   HIL loop figures
#   make wire    regenerate the Python mirror of the wire types from ipc_schema
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
CARGO ?= cargo
BIN := target/release/dmpwalk
OUT ?= out

.PHONY: all setup venv build demo test lint test-rust test-python test-hil wire clean

all: build

setup: venv build

# The sim host's Python environment, pinned (sim_host/requirements.txt).
venv: $(VENV)/.installed

$(VENV)/.installed: sim_host/requirements.txt sim_host/pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r sim_host/requirements.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e sim_host
	touch $@

build:
	$(CARGO) build --release --workspace --all-targets

wire:
	$(CARGO) run --release -q -p dmpwalk --bin dmpwalk -- schema --python > sim_host/src/sim_host/wire.py

# The main job: stand, start, walk, change speed and step length once, stop, stand (lockstep,
# headless); then the feet's tracking plot and an animated GIF rendered offscreen.
DEMO := $(OUT)/demo
demo: setup
	mkdir -p $(DEMO)
	$(BIN) hil --config configs/walk.toml --script configs/scripts/demo.toml --duration 34 --out $(DEMO)
	$(PY) -m sim_host.figures tracking --target $(DEMO)/feet_target.csv \
		--measured $(DEMO)/feet_measured.csv --out $(DEMO)/feet_tracking.png --start 10 --length 4
	MUJOCO_GL=egl $(PY) -m sim_host.render --width 400 --height 300 video \
		--telemetry $(DEMO)/telemetry.csv --sim-config configs/sim/flat.toml \
		--out $(DEMO)/walk.gif --fps 10 --speedup 2
	@echo "demo output in $(DEMO)/: summary.json (distance, speed, falls, loop statistics),"
	@echo "  feet_measured.csv + feet_target.csv (t,left_x,...,right_z), feet_tracking.png, walk.gif,"
	@echo "  telemetry.csv (every tick)"

lint: venv
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --release --workspace --all-targets -- -D warnings
	$(VENV)/bin/ruff check sim_host
	$(VENV)/bin/ruff format --check sim_host

test-rust: build
	$(CARGO) test --release --workspace --exclude dmpwalk-tests

test-python: venv
	cd sim_host && ../$(VENV)/bin/python -m pytest -q

# Cross-process tests: one at a time, each with its own service prefix.
test-hil: setup
	$(CARGO) test --release -p dmpwalk-tests -- --test-threads=1

test: setup lint test-rust test-python test-hil

clean:
	$(CARGO) clean
	rm -rf $(VENV) $(OUT)
