# Two commands for a new user: `make demo` (the default build) and `make test` (what CI runs).
# Each creates .venv and installs trussim into it first if needed.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
export OPENBLAS_NUM_THREADS := 1
export MUJOCO_GL ?= egl

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,ray]'
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/trussim build a-bridge-3d --world physics --assemblers 4 --deliverers 4 \
		--seed 0 --max-time 9000 --out runs/demo
	$(BIN)/trussim render runs/demo --out runs/demo.mp4 --png runs/demo.png
	$(BIN)/trussim plot runs/demo --out runs/demo-plots
	$(BIN)/trussim build a-bridge-3d --world kinematic --assemblers 4 --deliverers 4 \
		--seed 0 --out runs/demo-kinematic
	$(BIN)/trussim partition a-bridge-3d --robots 4 --seed 0 --plot runs/demo-partition.png
	@echo "outputs:"
	@echo "  runs/demo.mp4, runs/demo.png  the a-bridge-3d physics build (MuJoCo, 4 + 4 robots): video, last frame"
	@echo "  runs/demo/          its run folder (summary.json, final_pose.json, states.npz, scene.mjb, ...)"
	@echo "  runs/demo-plots/    masses, demand, cost and parts placed over time"
	@echo "  runs/demo-kinematic/  the same build by point robots (trussim render it for a video)"
	@echo "  runs/demo-partition.png  equal-mass partition of a-bridge-3d"

test: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/trussim bench

clean:
	rm -rf runs build dist *.egg-info
