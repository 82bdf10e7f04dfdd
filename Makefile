# honeycut — the two commands of the quick start are `make demo` and `make test`.
# Both install the system packages they need (Debian/apt) when missing.

CARGO ?= cargo
# A target directory outside the repo survives fresh clones on the same machine; it holds
# only build outputs, never installed packages, so it cannot hide a missing install step.
export CARGO_TARGET_DIR ?= $(HOME)/.cache/honeycut-target
# System packages: fonts for the text in PNG pictures; Python for the official Rerun CLI;
# OpenCV and clang for the scanning (the opencv crate generates its bindings with libclang);
# a one-node Slurm for the test that runs a validation study as a job array; cmake and socat
# to build the real grblHAL core (third_party/grblhal) and serve it on a pty for the driver tests;
# an X server in memory, mesa's software Vulkan and ImageMagick for the console's window test
# and its snapshots (wgpu on lavapipe), and the X libraries winit loads at run time.
APT_PACKAGES := fonts-dejavu-core python3 python3-venv libopencv-dev libclang-dev clang slurmctld slurmd slurm-client cmake socat \
	xvfb xauth mesa-vulkan-drivers libvulkan1 imagemagick libxkbcommon-x11-0 libxcursor1 libxrandr2 libxi6 libx11-xcb1
# The official Rerun CLI of the SDK version the recordings are written with (driver/src/record.rs):
# the tests read recordings back with it. Viewers: `pip install rerun-sdk==$(RERUN_VERSION)`.
RERUN_VERSION := 0.36.3
RERUN_VENV ?= $(HOME)/.cache/honeycut-venv
export HONEYCUT_RERUN ?= $(RERUN_VENV)/bin/rerun

.PHONY: all deps demo test bench stress lint fmt check-deps clean

all: test

deps:
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing system packages:$$missing"; \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; else SUDO=sudo; fi; \
	  log=$$(mktemp); \
	  if ! { $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends $$missing; } >"$$log" 2>&1; then \
	    tail -n 30 "$$log"; echo "installing$$missing failed (the log above)"; exit 1; \
	  fi; rm -f "$$log"; \
	fi
	@if ! "$(HONEYCUT_RERUN)" --version 2>/dev/null | grep -q "$(RERUN_VERSION)"; then \
	  echo "installing rerun-sdk==$(RERUN_VERSION) into $(RERUN_VENV) (the official Rerun CLI)"; \
	  python3 -m venv "$(RERUN_VENV)" && "$(RERUN_VENV)/bin/pip" install -q --disable-pip-version-check "rerun-sdk==$(RERUN_VERSION)" && \
	  "$(HONEYCUT_RERUN)" analytics disable >/dev/null 2>&1 || true; \
	fi

# The build first, with cargo's progress (a cold build is ~20 min on 2 cores), then the run,
# quiet (no second build: the run finds the binary up to date).
demo: deps
	$(CARGO) build --release --bin honeycut
	$(CARGO) run --release --quiet --bin honeycut -- demo --out demo-out

# The real grblHAL core's tests run in a pass of their own, after the rest: its simulator is
# a CPU-bound loop that stalls past any sensible watchdog beside tests that load every core
# (seen in CI: no status reply for 5 s beside the perspective scanning study).
test: deps check-deps
	$(CARGO) test --workspace -- --skip grblhal::
	$(CARGO) test --test integration -- grblhal::

bench: deps
	$(CARGO) bench --bench foundation --bench planner --bench twin --bench driver --bench scanning --bench validate
	$(CARGO) bench -p physics --bench rapier
	HONEYCUT_BENCH_COMPRESS=1 $(CARGO) bench --bench physics

# Longer randomised runs than `make test`: the planner's promises over 500 seeds × 7 shapes
# × 3 presets, 1,000 random plunges (250 blocks × 4) on the physics model, and aramid
# under the dome at the default lens scanned over 30 seeds × 3 presets (minutes).
stress: deps
	HONEYCUT_PLAN_SEEDS=500 $(CARGO) test --release --test integration -- planning::plans_keep
	HONEYCUT_PHYSICS_SEEDS=250 $(CARGO) test --release --test integration -- physics::fast_plunges_on_random_blocks physics::rapier_plunges_on_random_blocks
	HONEYCUT_SCAN_SEEDS=300 $(CARGO) test --release --test integration -- scanning::recognition_of_aramid_under_a_dome

check-deps:
	@sh scripts/check-deps.sh

lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --all-targets -- -D warnings

fmt:
	$(CARGO) fmt --all

clean:
	rm -rf demo-out
