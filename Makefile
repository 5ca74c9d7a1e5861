# Two commands for a new user: `make demo` (the default build) and `make test` (what CI runs).
# Each creates .venv and installs trussim into it first if needed.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
export OPENBLAS_NUM_THREADS := 1
export MUJOCO_GL ?= egl

.PHONY: demo demo-bridge test lint bench clean

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/trussim build a-bridge-3d --world kinematic --assemblers 4 --deliverers 4 \
		--seed 0 --out runs/demo
	$(BIN)/trussim partition a-bridge-3d --robots 4 --seed 0 --plot runs/demo-partition.png
	$(BIN)/trussim build tests/data/portal.toml --world physics --assemblers 2 --deliverers 2 \
		--seed 0 --out runs/demo-physics
	$(BIN)/trussim render runs/demo-physics --out runs/demo-physics.mp4 --png runs/demo-physics.png
	$(BIN)/trussim render runs/demo --out runs/demo-kinematic.mp4 --png runs/demo-kinematic.png
	$(BIN)/trussim plot runs/demo --out runs/demo-plots
	@echo "outputs:"
	@echo "  runs/demo-physics.mp4, runs/demo-physics.png  MuJoCo build video and its last frame"
	@echo "  runs/demo-physics/   physics run folder (final_pose.json, states.npz, scene.mjb, ...)"
	@echo "  runs/demo/, runs/demo-kinematic.mp4, runs/demo-plots/  kinematic a-bridge-3d build"
	@echo "  runs/demo-partition.png  equal-mass partition of a-bridge-3d"

# The whole a-bridge-3d physics build (240 parts, 4 + 4 robots) and its video: about
# 14 minutes on 2 cores, so it is not part of `make demo`.
demo-bridge: $(STAMP)
	$(BIN)/trussim build a-bridge-3d --world physics --assemblers 4 --deliverers 4 \
		--seed 0 --max-time 9000 --out runs/demo-bridge
	$(BIN)/trussim render runs/demo-bridge --out runs/demo-bridge.mp4 --png runs/demo-bridge.png
	@echo "outputs:"
	@echo "  runs/demo-bridge.mp4, runs/demo-bridge.png  a-bridge-3d physics build video, last frame"
	@echo "  runs/demo-bridge/    its run folder (final_pose.json, states.npz, scene.mjb, ...)"

test: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/trussim bench

clean:
	rm -rf runs build dist *.egg-info
