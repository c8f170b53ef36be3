# One entry point. `make demo` and `make test` set up .venv themselves on a fresh machine.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
MAP     ?= room-32-32-4
ROBOTS  ?= 3
PLANNER ?= minpos
OUT     ?= out/explore

.PHONY: setup explore demo test bench clean

setup: $(STAMP)

# EGL (Mesa) renders offscreen without a display; install it when missing and we may (root, apt).
$(STAMP): pyproject.toml
	@if ! ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1'; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libegl1 libgl1 libgl1-mesa-dri >/dev/null; \
	  else echo "warning: libEGL not found; offscreen rendering needs Mesa EGL (apt-get install libegl1 libgl1-mesa-dri)"; fi; \
	fi
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[test,plots,ray]'
	@touch $(STAMP)

# The main job: a team explores a bundled map; writes $(OUT)/metrics.json, exploration.mp4 and final.png.
explore: $(STAMP)
	$(VENV)/bin/mjexplore explore $(MAP) --robots $(ROBOTS) --planner $(PLANNER) --comm-success 0.8 --seed 0 \
	  --out $(OUT) --video $(OUT)/exploration.mp4

demo: $(STAMP)
	$(VENV)/bin/mjexplore demo $(MAP) --robots $(ROBOTS) --seconds 30 --seed 0 --out out/demo

test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) benchmarks/run_all.py

clean:
	rm -rf $(VENV) out .pytest_cache
