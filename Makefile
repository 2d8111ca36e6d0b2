# SwarmTouch top-level build. The two commands a user needs:
#   make demo   set up everything, then run the whole system in simulation
#   make test   set up everything, then run every test (Python, native firmware, AVR build, simavr)
# Both are idempotent: they only redo the steps whose inputs changed.

PYTHON ?= python3
VENV   := .venv
VPY    := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: all demo test fuzz setup sysdeps venv generate check-generated firmware flash pio-test pio-flash hardware clean

all: test

setup: sysdeps venv

sysdeps:
	@scripts/ensure-system-packages

venv: $(STAMP)

# Reinstall when the package metadata changes; an editable install picks up code edits by itself.
$(STAMP): pyproject.toml
	@test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install -q --upgrade pip
	$(VPY) -m pip install -q -e '.[dev]'
	@touch $@

demo: setup
	$(VENV)/bin/swarmtouch demo

# The suite runs on WORKERS xdist processes, more than this 2-core machine's cores: most tests
# wait on real-time flights, child processes and sockets (a demo flight uses ~0.55 core).
# --dist loadgroup keeps the real-time tests on one worker, one at a time, and each shared
# fixture's users together; tests are handed out longest chain first, in the order
# tests/xdist_groups.py gives (--no-loadscope-reorder). WORKERS=0 runs everything in one process.
# The 25 slowest tests close every run, so the suite's 5-minute budget (issue 19) stays visible.
# Three workers, not four: clean-clone runs on a quiet machine took 249-265 s of pytest on four
# but each of three failed one or two different flights, once because the simulated world's
# process froze for 1.66 s (world_truth.csv); on three, 288 s and all 1528 passed.
WORKERS ?= 3
PYTEST_ARGS ?= -n $(WORKERS) --dist loadgroup --no-loadscope-reorder --durations=25

# Python may write bytecode here even where the environment says not to: the suite starts ~a
# hundred Python processes (demo worlds, runtimes, link hosts, CLIs) and every xdist worker
# collects every test module; without __pycache__ (gitignored) each one compiles our sources and
# rewrites the tests' asserts again (collection: 9.4 -> 4.5 CPU-s per worker).
test: setup
	PYTHONDONTWRITEBYTECODE= $(VPY) -m pytest $(PYTEST_ARGS)

# The glove firmware's libFuzzer target for 10 minutes (make test gives it 20 s).
fuzz: setup
	SWARMTOUCH_FUZZ_SECONDS=600 $(VPY) -m pytest tests/firmware/test_fuzz.py

# Regenerate the protocol code from protocol/swarmtouch.toml (commit the result).
generate:
	$(PYTHON) protocol/generate.py

check-generated:
	$(PYTHON) protocol/generate.py --check

# Glove firmware for the Arduino UNO with Debian's toolchain (see firmware/glove/README.md).
firmware: sysdeps
	$(MAKE) -C firmware/glove uno BUILD=$(CURDIR)/build

flash: sysdeps
	$(MAKE) -C firmware/glove flash BUILD=$(CURDIR)/build PORT=$(PORT)

# The PlatformIO route offline, as CI runs it: `pio test -e native_offline -v`, then
# `pio run -e uno_offline` (our dev-platforms in firmware/glove/pio-offline, Debian's toolchains).
pio-test: setup
	$(VPY) firmware/glove/pio-offline/pio_offline.py

pio-flash: setup
	@test -n "$(PORT)" || { echo "Say which serial port the UNO is on: make pio-flash PORT=/dev/ttyACM0" >&2; exit 2; }
	$(VPY) firmware/glove/pio-offline/pio_offline.py run -e uno_offline -t upload --upload-port $(PORT)

# Regenerate the glove's schematic (SVG + PNG), BOM table and level table from firmware/glove/hardware/generate.py.
hardware: venv
	$(VPY) firmware/glove/hardware/generate.py

clean:
	rm -rf build .pytest_cache
