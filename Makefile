# skingim developer commands. On a fresh machine: `make setup`, then `make test`.
PY ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
SHARED ?= $(abspath ../shared/datasets)
export SKINGIM_DATASETS ?= $(SHARED)

.PHONY: setup system-deps test test-fast test-all lint bench plugin gui-smoke docs reproduce update-metrics clean fuzz

# Debian packages the plugin build needs (the Python dependencies come from PyPI, pinned), then the
# browser of the player tests, node for the player's pose decoder test (tests/test_poses.py) and the
# export (npm: Debian's own package when node came without it, see system-deps) and the X tools of
# the GUI smoke test (xvfb-run, xauth, xdotool, xwininfo from x11-utils, xwd from x11-apps)
APT_PACKAGES := python3-venv cmake ninja-build g++ qtbase5-dev libqt5opengl5-dev libeigen3-dev \
	libglew-dev libgl-dev libglu1-mesa-dev xz-utils dpkg-dev chromium chromium-driver nodejs \
	xvfb xauth xdotool x11-utils x11-apps

# Blender's bpy (the FBX reader, skingim.io.fbx) goes in without its dependencies: its wheel pins
# numpy<2, which the rest of the project cannot use, and the FBX importer runs on numpy 2
BPY := bpy==5.0.1

setup: system-deps
	$(PY) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip
	$(VPY) -m pip install --quiet -e '.[dev]'
	$(VPY) -m pip install --quiet --no-deps $(BPY)
	# three, gltf-validator, gltfpack and meshoptimizer for `skingim export`, the gltfpack baseline and
	# their tests (player/package-lock.json; the npm of a node that bundles it, e.g. NodeSource's, else
	# Debian's package npm)
	npm ci --prefix player --no-audit --no-fund --loglevel=error
	@echo "make setup: done. The MeshLab plugin (for MeshLab and the pymeshlab filters ms.apply_skingim_*) is built apart: run 'make plugin' (make test does)"

# installs the Debian packages when run as root on a Debian-like machine; says what to install otherwise
system-deps:
	@if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	  apt-get -o DPkg::Lock::Timeout=600 update -qq && DEBIAN_FRONTEND=noninteractive \
	    apt-get -o DPkg::Lock::Timeout=600 install -y -qq $(APT_PACKAGES) >/dev/null && \
	  { command -v npm >/dev/null 2>&1 || DEBIAN_FRONTEND=noninteractive \
	    apt-get -o DPkg::Lock::Timeout=600 install -y -qq npm >/dev/null; }; \
	else echo "make setup: install these Debian packages first if missing: $(APT_PACKAGES)"; fi

# the MeshLab plugin in both flavours: plugins/build/libfilter_skingim_double.so (MeshLab 2025.07d,
# pymeshlab) and libfilter_skingim_float.so (the stock MeshLab 2025.07; the first build compiles a
# float libmeshlab-common into ~/.cache/skingim, minutes on 2 cores)
plugin:
	bash plugins/build.sh $(abspath $(VPY)) both

# Test lanes. `make test` (CI's) is the default suite: everything but the slow tests, on every core
# (pytest-xdist; a module stays on one worker, tests/conftest.py starts the longest modules first),
# about 10 min on 2 cores. `make test-fast` is the unit lane (no encodes of real clips, no Chromium,
# Blender, node or MeshLab: tests marked heavy, player or plugin), under 2 min. `make test-all` adds
# the slow tests. TEST_JOBS=0 runs in one process (e.g. to read one test's output in order).
TEST_JOBS ?= auto
XDIST := $(if $(filter 0,$(TEST_JOBS)),-p no:xdist,-n $(TEST_JOBS) --dist loadscope --no-loadscope-reorder)

test: plugin
	$(VPY) -m pytest -q $(XDIST)

test-fast:
	$(VPY) -m pytest -q $(XDIST) -m 'not slow and not heavy and not player and not plugin'

# the slow tests too
test-all: plugin
	$(VPY) -m pytest -q $(XDIST) -m ''

lint:
	$(VENV)/bin/ruff check filters evaluation tests datasets_scripts

# property-based fuzzing of the .sgim reader and decoder (tests/fuzz_sgim.py) for FUZZ_SECONDS;
# the default test suite runs the same fuzzer for about a minute (tests/test_fuzz.py)
FUZZ_SECONDS ?= 600
fuzz:
	$(VPY) tests/fuzz_sgim.py $(FUZZ_SECONDS)

# benchmarks print JSON figures; they are not tests
bench:
	$(VPY) evaluation/bench_gim.py
	$(VPY) evaluation/bench_skinning.py
	$(VPY) evaluation/bench_video.py
	$(VPY) evaluation/bench_draco.py
	$(VPY) evaluation/bench_decompose.py
	$(VPY) evaluation/bench_codec.py
	$(VPY) evaluation/bench_segments.py
	$(VPY) evaluation/bench_memory.py
	nice -n 10 $(VPY) evaluation/bench_scale.py

# the paper's tables and figures plus the baselines, measured on the shared data -> results/
reproduce:
	$(VPY) -m evaluation.reproduce

# rewrite the CI metric baseline (evaluation/metrics_baseline.json); its diff shows in review
update-metrics:
	$(VPY) -m evaluation.regression --update

# MeshLab GUI smoke test, float and double MeshLab 2025.07 (not in the default CI run). Installs the X
# tools it needs (root + apt) or names the missing one before it builds MeshLab (about 10 min once).
gui-smoke:
	bash plugins/gui_smoke.sh

# regenerate docs/filters.md from the filter specs
docs:
	$(VPY) -c "import skingim.filters as f; f.write_docs('docs/filters.md')"

clean:
	rm -rf build dist *.egg-info filters/*.egg-info .pytest_cache plugins/build
