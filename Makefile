# dmpwalk: `make demo` and `make test` set everything up from a fresh clone and run.
#
#   make demo    build everything, create the Python environment, run the main job headless
#   make test    the same set-up, then lint and every Rust and Python test (what CI runs)
#   make bench   criterion benchmarks          make bench-hil   HIL loop figures
#   make figures docs/ images and the README's measured tables, from their commands
#   make reports the robustness and feedback-gains tables from docs/data/ (make figures does too)
#   make wire    regenerate the sim host's generated modules (wire types, robot rules)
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

setup: venv build systemd-analyze

# The sim host's Python environment, pinned (sim_host/requirements.txt), with the trial
# runner's optional Ray executor (sim_host/requirements-ray.txt: `--ray ADDRESS`), and its one
# compiled kernel (the sole load cells' per-step arithmetic, called through ctypes).
SOLE_KERNEL := sim_host/src/sim_host/simulation/_sole.so
venv: $(VENV)/.installed $(SOLE_KERNEL)

$(SOLE_KERNEL): sim_host/src/sim_host/simulation/sole.c
	$(CC) -O2 -shared -fPIC -Wall -Wextra -Werror -o $@ $<

$(VENV)/.installed: sim_host/requirements.txt sim_host/requirements-ray.txt sim_host/pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r sim_host/requirements.txt \
		-r sim_host/requirements-ray.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e sim_host
	touch $@

build:
	$(CARGO) build --release --workspace --all-targets

# The sim host's generated modules: the wire's ctypes mirror and robot.toml's rules (the
# controller's are the truth); tests fail when either is stale.
wire:
	$(CARGO) run --release -q -p dmpwalk --bin dmpwalk -- schema --python > sim_host/src/sim_host/wire.py
	$(CARGO) run --release -q -p dmpwalk --bin dmpwalk -- schema --robot-limits \
		> sim_host/src/sim_host/simulation/robot_limits.py

# The main job: stand, start, walk, change speed and step length once, stop, stand (lockstep,
# headless); then the feet's tracking plot and an animated GIF rendered offscreen.
DEMO := $(OUT)/demo
demo: setup
	mkdir -p $(DEMO)
	$(BIN) hil --config configs/walk.toml --script configs/scripts/demo.toml --duration 34 --out $(DEMO)
	$(PY) -m sim_host.figures tracking --target $(DEMO)/feet_target.csv \
		--measured $(DEMO)/feet_measured.csv --out $(DEMO)/feet_tracking.png --start 10 --length 4
	MUJOCO_GL=egl $(PY) -m sim_host.figures.render --width 400 --height 300 video \
		--telemetry $(DEMO)/telemetry.csv --sim-config configs/sim/flat.toml \
		--out $(DEMO)/walk.gif --fps 10 --speedup 2
	@echo "demo output in $(DEMO)/: summary.json (distance, speed, falls, loop statistics),"
	@echo "  feet_measured.csv + feet_target.csv (t,left_x,...,right_z), feet_tracking.png, walk.gif,"
	@echo "  telemetry.csv (every tick)"

lint: venv check-layers
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --release --workspace --all-targets -- -D warnings
	$(VENV)/bin/ruff check sim_host tools
	$(VENV)/bin/ruff format --check sim_host tools

# The layering rule: the pure core (controller/core) depends on none of CORE_FORBIDDEN and opens
# no file, process or socket. Its tree is resolved with `-p dmpwalk-core` alone: with the runtime
# selected too, cargo unifies ipc_schema's `iceoryx2` feature into it, and iceoryx2 would show up
# under ipc_schema (and compile into the core) although the core never asks for it. The last step
# builds the core by itself the same way, so a core that needs the feature does not compile.
CORE_FORBIDDEN := iceoryx2 serde_json mcap indicatif rtrb sd-notify signal-hook
.PHONY: check-layers
check-layers:
	@tree="$$($(CARGO) tree -p dmpwalk-core -e normal --prefix none)"; \
	for c in $(CORE_FORBIDDEN); do \
	  if grep -q "^$$c v" <<<"$$tree"; then \
	    echo "layering: dmpwalk-core depends on $$c (cargo tree -p dmpwalk-core -e normal -i $$c)"; \
	    exit 1; \
	  fi; \
	done
	@if grep -rnE 'std::(fs|process|net|env|thread)\b|File::|Command::' controller/core/src; then \
	  echo "layering: dmpwalk-core does file, process, thread or environment I/O (above)"; exit 1; \
	fi
	$(CARGO) check --release -q -p dmpwalk-core
	@echo "layering: dmpwalk-core is pure (no $(CORE_FORBIDDEN); no file or process I/O)"

test-rust: build
	$(CARGO) test --release --workspace --exclude dmpwalk-tests

test-python: venv
	cd sim_host && ../$(VENV)/bin/python -m pytest -q

# The README's (and docs/feedback_gains.md's) measured tables against the committed generated
# files they came from (a table edited by hand, or a generated file not embedded, fails naming
# the table and the row), and the reports against the results files in docs/data/.
.PHONY: check-readme
check-readme: venv
	$(PY) tools/figures.py check
	$(PY) -m pytest -q -p no:cacheprovider tools/tests

# Cross-process tests: one at a time, each with its own service prefix.
test-hil: setup
	$(CARGO) test --release -p dmpwalk-tests -- --test-threads=1

# The ride-through tests (issue 16), realtime, kept out of `make test`: a 30 ms stop of either
# process is ridden through, but a stall of the machine itself past the 50 ms bound (seen on the
# idle 2-core VM) makes it a safe stop (a short-stop trial in which the test's stall probe saw
# one is invalid and run again, at most three trials); a 300 ms stop ends in a safe stop and
# the robot stands up (the stand-up from mid-step is tested deterministically in lockstep by
# tests/recovery.rs, in make test), but stalls make further safe stops. Run them on an idle
# machine.
.PHONY: test-ride-through
test-ride-through: setup
	$(CARGO) test --release -p dmpwalk-tests --test ride_through -- --ignored --test-threads=1

# The fall rate of the recovery after a long gap (issue 16) over many seeded stop phases, in
# lockstep (tests/recovery.rs): RECOVERY_DRAWS per side, RECOVERY_SEED, RECOVERY_GAP_MS;
# RECOVERY_TRACE=DIR writes every draw's ticks as CSV. About 3 s a draw.
RECOVERY_DRAWS ?= 30
RECOVERY_SEED ?= 7
.PHONY: test-recovery
test-recovery: setup
	RECOVERY_DRAWS=$(RECOVERY_DRAWS) RECOVERY_SEED=$(RECOVERY_SEED) $(CARGO) test --release \
		-p dmpwalk-tests --test recovery -- --ignored --nocapture fall_rate_after_a_long_gap

# `dmpwalk` installed by `cargo install --root TMP` works outside the checkout (issue 14.2). Kept
# out of make test: the install may rebuild the binary the other cross-process tests run.
.PHONY: test-install
test-install: build
	$(CARGO) test --release -p dmpwalk-tests --test tools -- --ignored an_installed_binary

test: setup lint test-rust test-python check-readme test-hil

clean:
	$(CARGO) clean
	rm -rf $(VENV) $(OUT) $(SOLE_KERNEL)

# Benchmarks (issue 9); they regenerate BENCHMARKS.md. Run them on an otherwise idle machine, one
# at a time: the IPC ping-pong and the HIL loop need both cores.
.PHONY: bench bench-hil bench-report

# Every criterion benchmark (DMP, IK, whole tick, IPC round trips against sockets), then the report.
bench: setup
	$(CARGO) bench -p dmpwalk-benches
	$(PY) benches/report.py

# The HIL loop: lockstep full loop vs the sim host alone (20 s each), realtime 60 s, each realtime
# run next to cyclictest with the same period, policy and duration (the machine's own floor);
# then the report. HIL_ARGS passes options to benches/hil.py (e.g. --realtime 10).
HIL_ARGS ?=
bench-hil: setup rt-tests
	$(PY) benches/hil.py $(HIL_ARGS)
	$(PY) benches/report.py

# cyclictest (Debian's rt-tests), the wake-up lateness floor bench-hil compares the loop with.
# Installed when missing and running as root with apt-get (as CI does); otherwise bench-hil
# stops with the install hint.
.PHONY: rt-tests
rt-tests:
	@command -v cyclictest >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing rt-tests (for cyclictest)"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	      --no-install-recommends rt-tests >/dev/null; \
	  else \
	    echo "bench-hil needs cyclictest: apt-get install rt-tests (as root)" >&2; exit 1; \
	  fi; }

# BENCHMARKS.md again from the last results (target/criterion, target/bench-results).
bench-report: venv
	$(PY) benches/report.py

# Issue 13.5: every image in docs/ and every measured table of the README and docs/ from the
# commands that produce them (tools/figures.py says which): the walk, Fig. 3 kinematic and
# simulated (one and three demonstrations), Fig. 4, and BENCHMARKS.md's targets (as committed:
# `make bench` and `make bench-hil` regenerate BENCHMARKS.md), then `reports`. Tables go to
# docs/generated/*.md and into README.md and docs/feedback_gains.md between their markers;
# intermediate runs to $(OUT)/figures. A few minutes of lockstep runs; FIGURES_JOBS trial
# workers (default 1: the machine is shared).
FIGURES_JOBS ?= 1
.PHONY: figures reports
figures: setup
	$(PY) tools/figures.py run --bin $(BIN) --out $(OUT)/figures --jobs $(FIGURES_JOBS)

# The long sweeps' tables and figure from their committed results files alone (seconds, no
# trial runs): docs/data/robustness/trials.csv (a trials.csv of `make robustness`, or of
# `dmpwalk robustness` runs of configs/robustness.toml's categories joined: its rows must be
# this protocol's trials) gives the README's robustness table (docs/generated/robustness.md,
# via `dmpwalk robustness --report`) and docs/robustness.png; docs/data/feedback-gains/PAIR/
# trials.csv (tools/feedback_gains.py's per-pair files) gives docs/feedback_gains.md's result
# (docs/generated/feedback_gains.md). To publish a new run: copy its trials.csv there, then
# `make reports` (`make figures` runs it too) and commit docs/. Each report names its results
# file's SHA-256; `make check-readme` fails while a results file differs from its report's.
reports: build venv
	$(PY) tools/figures.py reports --bin $(BIN) --out $(OUT)/figures

# Issue 8: the controller as a service.
.PHONY: soak fuzz systemd-analyze

# systemd-analyze, for the unit-file test (tests/daemon.rs: `systemd-analyze verify` on
# configs/dmpwalk.service). Installed from Debian's packages when missing and running as root
# (as CI does); otherwise, or if the install fails, a note says so: the unit-file test then
# fails with the same install hint (it never skips).
systemd-analyze:
	@command -v systemd-analyze >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing systemd (for systemd-analyze)"; \
	    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
	        --no-install-recommends systemd >/dev/null; } \
	      || echo "note: could not install systemd: the unit-file test will fail until \
	systemd-analyze is installed (apt-get install systemd)"; \
	  else \
	    echo "note: no systemd-analyze: the unit-file test will fail until it is installed \
	(as root: apt-get install systemd)"; \
	  fi; }

# Ten minutes of realtime running next to the realtime sim host (600,000 ticks; standing with a
# 15 s walking bout each minute): zero non-finite values (commands, telemetry), no RSS growth
# after the first second, missed ticks counted. SOAK_SECONDS=60 for a shorter one. The figures
# go to target/bench-results/soak/soak.json (and summary.json, telemetry.mcap), are printed and
# appear in BENCHMARKS.md.
soak: setup
	SOAK_OUT=$(abspath target/bench-results/soak) $(CARGO) test --release -p dmpwalk-tests \
		--test daemon -- --ignored --nocapture --test-threads=1 soak_ten_minutes_realtime
	$(PY) benches/report.py

# The parsers' fuzz targets for longer than `make test` runs them (FUZZ_CASES per target).
FUZZ_CASES ?= 200000
fuzz: build
	FUZZ_CASES=$(FUZZ_CASES) $(CARGO) test --release -p dmpwalk-tests --test fuzz -- --nocapture

# Issue 15.3 / 17: the robustness protocol through the trial runner (JOBS worker processes;
# default, the runner's: the number of cores). RESUME=1 finishes an interrupted run. To publish
# it in the README: cp $(OUT)/robustness/trials.csv docs/data/robustness/ && make reports (an
# interrupted run: `$(BIN) robustness --report $(OUT)/robustness/results.csv --out DIR` first
# writes DIR/trials.csv from its results.csv).
.PHONY: robustness bench-sweep
JOBS ?=
robustness: setup
	$(BIN) robustness --config configs/robustness.toml --out $(OUT)/robustness \
		$(if $(JOBS),--jobs $(JOBS),) $(if $(RESUME),--resume,)

# Where the stairs falls of the last `make robustness` begin and how the soles stood on the
# flight, beside 30 walks that crossed (docs/feedback_gains.md, "The stairs descent, read from
# telemetry"): each trial walked again from its spec with its telemetry kept.
.PHONY: stairs-footholds
stairs-footholds: setup
	$(PY) tools/stairs_footholds.py --from $(OUT)/robustness --out $(OUT)/stairs-footholds \
		--crossed 30 $(if $(JOBS),--jobs $(JOBS),)

# Trials per minute of the runner with --jobs 1 and --jobs 2 for the same BENCH_TRIALS trials
# (the tiny protocol's level and friction draws), and the overhead per trial (the trial's wall
# time against its simulated loop time); results in target/bench-results/sweep/. Loads both
# cores for minutes: run it on a quiet machine. BENCH_RAY=ADDRESS adds a run on that Ray cluster
# (e.g. a local head with 2 CPUs, README "On a Ray cluster").
BENCH_TRIALS ?= 20
BENCH_RAY ?=
bench-sweep: setup
	$(PY) benches/sweep.py --bin $(BIN) --trials $(BENCH_TRIALS) --out target/bench-results/sweep \
		$(if $(BENCH_RAY),--ray $(BENCH_RAY),)
