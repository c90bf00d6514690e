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

.PHONY: all setup demo test lint bench batch fixtures clean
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
BATCH_NAMES := $(sort $(basename $(notdir $(wildcard $(SRC)/*.obj $(SRC)/*.gltf $(SRC)/*.glb))))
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

batch: $(BATCH_OUT)

# ---- the demo --------------------------------------------------------------------------
DEMO := out/cylinder.glb out/cylinder_rigid.glb out/cylinder_step.gltf out/cylinder.npz

out/cylinder.glb: $(SOURCES) | $(PY_STAMP)
	@mkdir -p out
	$(SK) cylinder -o $@ --weights linear --color-weights
out/cylinder_rigid.glb: $(SOURCES) | $(PY_STAMP)
	@mkdir -p out
	$(SK) cylinder -o $@ --weights rigid --color-weights
out/cylinder_step.gltf: $(SOURCES) | $(PY_STAMP)
	@mkdir -p out
	$(SK) cylinder -o $@ --interpolation step --embed
out/cylinder.npz: out/cylinder.glb
	$(SK) bake $< -o $@ --fps 30

demo: $(DEMO)
	$(MAKE) --no-print-directory batch SRC=fixtures DST=out/fixtures
	@echo "demo outputs are in out/"

# ---- tests, lint, benchmarks -----------------------------------------------------------
lint: $(PY_STAMP)
	$(BIN)/ruff check skin2gltf tests bench

test: setup lint
	PYOPENGL_PLATFORM=osmesa $(BIN)/python -m pytest -n 2 -q

bench: $(PY_STAMP)
	$(BIN)/python bench/bench_bake.py

fixtures: $(PY_STAMP)
	$(SK) monster -o fixtures

clean:
	rm -rf out .pytest_cache
