# One entry point. `make demo` and `make test` set up .venv themselves on a fresh machine.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
MAP     ?= room-32-32-4
ROBOTS  ?= 3
PLANNER ?= minpos
OUT     ?= out/explore

LOCK   := requirements.lock
EXTRAS := learn,test,plots,ray

.PHONY: setup explore demo test bench lock wheel-check clean gallery

setup: $(STAMP)

# EGL (Mesa) renders offscreen without a display; install it when missing and we may (root, apt).
# Every package comes at the version of the committed lock, the set the suite passed with (`make lock` refreshes it).
$(STAMP): pyproject.toml $(LOCK)
	@if ! ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1'; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libegl1 libgl1 libgl1-mesa-dri >/dev/null; \
	  else echo "warning: libEGL not found; offscreen rendering needs Mesa EGL (apt-get install libegl1 libgl1-mesa-dri)"; fi; \
	fi
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q -c $(LOCK) pip setuptools
	$(PY) -m pip install -q -c $(LOCK) -e '.[$(EXTRAS)]'
	@touch $(STAMP)

# Refresh the lock against the newest releases: a fresh venv, the newest packages, the whole suite, and only
# then the new lock (torch stays at the version pinned in pyproject.toml).
lock:
	rm -rf .venv-lock
	$(PYTHON) -m venv .venv-lock
	.venv-lock/bin/python -m pip install -q --upgrade pip setuptools
	.venv-lock/bin/python -m pip install -q --upgrade -e '.[$(EXTRAS)]'
	.venv-lock/bin/python -m pytest -q -p no:cacheprovider
	{ echo '# Exact versions the test suite passed with; made by `make lock` (Python 3.11, Linux x86_64).'; \
	  .venv-lock/bin/python -m pip freeze --all --exclude-editable | sed -e 's/+cpu$$//'; } > $(LOCK).tmp
	mv $(LOCK).tmp $(LOCK)
	rm -rf .venv-lock

# What a user of the wheel gets: build it, install it (no editable install, only the locked base dependencies)
# into a clean venv, and run a classic exploration on a bundled map from an unrelated folder.
wheel-check: $(STAMP)
	rm -rf .venv-wheel out/wheel
	$(PY) -m pip wheel -q --no-deps -w out/wheel .
	$(PYTHON) -m venv .venv-wheel
	.venv-wheel/bin/python -m pip install -q -c $(LOCK) out/wheel/mjexplore-*.whl
	cd "$$(mktemp -d)" && $(CURDIR)/.venv-wheel/bin/mjexplore --version && \
	  $(CURDIR)/.venv-wheel/bin/mjexplore explore room-32-32-4 --robots 3 --planner minpos --seed 0 --out wheel-run \
	    --video wheel-run/exploration.mp4 --frame-period 5 && \
	  test -s wheel-run/metrics.json && test -s wheel-run/exploration.mp4 && test -s wheel-run/final.png
	rm -rf .venv-wheel build

# The main job: a team explores a bundled map; writes $(OUT)/metrics.json, exploration.mp4 and final.png.
explore: $(STAMP)
	$(VENV)/bin/mjexplore explore $(MAP) --robots $(ROBOTS) --planner $(PLANNER) --comm-success 0.8 --seed 0 \
	  --out $(OUT) --video $(OUT)/exploration.mp4

# The README's gallery: a still of each 3D view of the main job, its summary picture and a small video.
gallery: $(STAMP)
	$(PY) -m mjexplore.app.gallery docs/gallery

demo: $(STAMP)
	$(VENV)/bin/mjexplore demo $(MAP) --robots $(ROBOTS) --seconds 30 --seed 0 --out out/demo

test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) benchmarks/run_all.py

clean:
	rm -rf $(VENV) .venv-lock .venv-wheel out .pytest_cache
