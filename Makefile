# skin2gltf: `make demo` and `make test` do all the set-up themselves on a fresh Debian machine.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
SK     := $(BIN)/skin2gltf
PY_STAMP   := $(VENV)/.installed
NODE_STAMP := tests/js/node_modules/.installed
DEB_STAMP  := $(VENV)/.debian
DEBIAN_PACKAGES := libosmesa6
# pyrender 0.1.45 pins PyOpenGL==3.1.0, whose OSMesa binding lacks OSMesaCreateContextAttribs;
# its other requirements come from the `render` extra, and it is installed with --no-deps.
PYRENDER := pyrender==0.1.45
SOURCES := $(shell find skin2gltf -name '*.py' 2>/dev/null)

.PHONY: all setup demo docs test lint bench bench-memory batch fixtures clean
all: demo

$(PY_STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check --upgrade pip
	$(BIN)/python -m pip install -q --disable-pip-version-check -e '.[dev,render,fast]'
	$(BIN)/python -m pip install -q --disable-pip-version-check --no-deps $(PYRENDER)
	touch $@

$(DEB_STAMP): scripts/ensure-debian-packages.sh | $(PY_STAMP)
	scripts/ensure-debian-packages.sh $(DEBIAN_PACKAGES)
	touch $@

$(NODE_STAMP): tests/js/package.json
	cd tests/js && npm install --no-package-lock --no-audit --no-fund --loglevel=error
	touch $@

setup: $(PY_STAMP) $(DEB_STAMP) $(NODE_STAMP)

# ---- batch conversion: make batch SRC=dir DST=dir [-j N] --------------------------------
SRC ?= fixtures
DST ?= out/batch
BVH_OPTIONS ?= --scale 0.01
# Input suffixes, as in skin2gltf/io/load.py's READERS (an .obj wins over the others).
BATCH_NAMES := $(sort $(basename $(notdir $(wildcard $(SRC)/*.obj $(SRC)/*.gltf $(SRC)/*.glb $(SRC)/*.bvh))))
BATCH_OUT   := $(addprefix $(DST)/,$(addsuffix .glb,$(BATCH_NAMES)))

.SECONDEXPANSION:
$(DST)/%.glb: $(SRC)/%.obj $$(wildcard $(SRC)/$$*.skeleton $(SRC)/$$*.animations) $(SOURCES) | $(PY_STAMP)
	@mkdir -p $(@D)
	$(SK) convert $< -o $@
$(DST)/%.glb: $(SRC)/%.gltf $$(wildcard $(SRC)/$$*.bin) $(SOURCES) | $(PY_STAMP)
	@mkdir -p $(@D)
	$(SK) convert $< -o $@
$(DST)/%.glb: $(SRC)/%.glb $(SOURCES) | $(PY_STAMP)
	@mkdir -p $(@D)
	$(SK) convert $< -o $@
$(DST)/%.glb: $(SRC)/%.bvh $(SOURCES) | $(PY_STAMP)
	@mkdir -p $(@D)
	$(SK) convert $< -o $@ $(BVH_OPTIONS)

batch: $(BATCH_OUT)

# ---- the demo --------------------------------------------------------------------------
# Rigs, a vertex cache and previews of the cylinder and the monster, all into out/.
MONSTER_WALK := --seconds-per-key 0.25 --playback pingpong --root-motion 0,0,0.667
DEMO := out/cylinder.glb out/cylinder_rigid.glb out/cylinder_step.gltf out/cylinder.npz \
        out/cylinder.pc2 out/monster_walk.glb \
        out/cylinder_sheet.png out/cylinder_rigid_weights.png out/cylinder_linear_weights.png \
        out/cylinder_skeleton.png out/cylinder.gif out/monster.png out/monster_walk.gif \
        out/monster_sheet.png out/cylinder_twist.glb out/deformers_twist.png \
        out/deformers_bend.png out/cylinder_cor.pc2
$(DEMO): | $(PY_STAMP) $(DEB_STAMP)

out/cylinder.glb: $(SOURCES)
	@mkdir -p out
	$(SK) cylinder -o $@ --weights linear --color-weights
out/cylinder_rigid.glb: $(SOURCES)
	@mkdir -p out
	$(SK) cylinder -o $@ --weights rigid --color-weights
out/cylinder_step.gltf: $(SOURCES)
	@mkdir -p out
	$(SK) cylinder -o $@ --interpolation step --embed
out/cylinder.npz out/cylinder.pc2: out/cylinder.glb
	$(SK) bake $< -o $@ --fps 30
out/monster_walk.glb: fixtures/monster.obj fixtures/monster.skeleton fixtures/monster.animations $(SOURCES)
	@mkdir -p out
	$(SK) convert $< -o $@ $(MONSTER_WALK)
out/cylinder_sheet.png: out/cylinder.glb
	$(SK) preview $< -o $@ --sheet 4x1 --end 3 --size 320x320 --quiet
out/cylinder_rigid_weights.png: out/cylinder_rigid.glb
	$(SK) preview $< -o $@ --mode weights --sheet 4x1 --end 3 --size 320x320 --quiet
out/cylinder_linear_weights.png: out/cylinder.glb
	$(SK) preview $< -o $@ --mode weights --sheet 4x1 --end 3 --size 320x320 --quiet
out/cylinder_skeleton.png: out/cylinder.glb
	$(SK) preview $< -o $@ --mode skeleton --sheet 4x1 --end 3 --size 320x320 --quiet
out/cylinder.gif: out/cylinder.glb
	$(SK) preview $< -o $@ --fps 12 --size 320x320 --quiet
out/monster.png: out/monster_walk.glb
	$(SK) preview $< -o $@ --time 0.5 --size 640x480 --quiet
out/monster_walk.gif: out/monster_walk.glb
	$(SK) preview $< -o $@ --fps 12 --size 480x320 --camera side --quiet
out/monster_sheet.png: out/monster_walk.glb
	$(SK) preview $< -o $@ --sheet 4x2 --end 2.75 --size 320x240 --camera three-quarter --quiet

out/cylinder_twist.glb: $(SOURCES)
	@mkdir -p out
	$(SK) cylinder -o $@ --pose twist --angles 0,180 --playback pingpong
out/deformers_twist.png: out/cylinder_twist.glb
	$(SK) preview $< -o $@ --method lbs,dqs,cor --time 1 --size 320x320 --quiet
out/deformers_bend.png: out/cylinder.glb
	$(SK) preview $< -o $@ --method lbs,dqs,cor --time 3 --size 320x320 --camera side --quiet
out/cylinder_cor.pc2: out/cylinder.glb
	$(SK) bake $< -o $@ --fps 30 --method cor

demo: $(DEMO)
	@$(MAKE) --no-print-directory batch SRC=fixtures DST=out/fixtures
	@echo "demo outputs are in out/"

# The README's pictures, regenerated by hand when the look changes.
docs: out/cylinder_sheet.png out/cylinder_rigid_weights.png out/cylinder_linear_weights.png \
      out/monster.png out/monster_sheet.png out/deformers_twist.png out/deformers_bend.png
	@mkdir -p docs
	cp $^ docs/

# ---- tests, lint, benchmarks -----------------------------------------------------------
lint: $(PY_STAMP)
	$(BIN)/ruff check skin2gltf tests bench

test: setup lint
	PYOPENGL_PLATFORM=osmesa $(BIN)/python -m pytest -n 2 -q

bench: $(PY_STAMP) $(DEB_STAMP)
	$(BIN)/python bench/bench_bake.py
	$(BIN)/python bench/bench_render.py
	$(BIN)/python bench/bench_bvh.py

# The bounded-memory check: a 1,000,000-vertex, 1,000-frame .pc2 bake (needs ~12 GB of disk).
bench-memory: $(PY_STAMP)
	$(BIN)/python bench/bench_bake.py --memory

fixtures: $(PY_STAMP)
	$(SK) monster -o fixtures

clean:
	rm -rf out .pytest_cache
