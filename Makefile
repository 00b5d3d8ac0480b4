# `make compare` and `make test` each do all set-up on a fresh machine (scripts/setup.sh),
# and skip it in well under 2 s when nothing changed (the stamp file).
VENV    := .venv
STAMP   := $(VENV)/.setup-stamp
BSTAMP  := $(VENV)/.browser-stamp
PYBIN   := $(VENV)/bin
OUT     ?= out
JOBS    ?= $(shell nproc 2>/dev/null || echo 2)

.PHONY: setup compare test lint addon bench cost clean

$(STAMP): requirements.lock pyproject.toml scripts/setup.sh
	scripts/setup.sh
	@touch $@

setup: $(STAMP)
	@command -v povray >/dev/null 2>&1 || scripts/setup.sh

# The report's browser test needs Debian's chromium.
$(BSTAMP): $(STAMP)
	scripts/setup.sh --browser
	@touch $@

# The add-on is also tested on Blender 4.2 and 4.5 LTS: cached venvs with the newest bpy of each line.
BPYLTS  := .venv-bpy42/.bpy-stamp .venv-bpy45/.bpy-stamp
.venv-bpy%/.bpy-stamp: scripts/setup_bpy_lts.sh
	scripts/setup_bpy_lts.sh $(shell echo $* | sed 's/./&./')

compare: setup
	$(PYBIN)/phong-approx run --scenes all --methods all --out $(OUT) --jobs $(JOBS)

lint: setup
	$(PYBIN)/ruff check .

test: setup $(BSTAMP) $(BPYLTS)
	$(PYBIN)/ruff check .
	$(PYBIN)/python -m pytest -q

bench: setup
	$(PYBIN)/phong-approx bench --jobs $(JOBS)

# what each method costs here (GLSL, C, SPIR-V, Cycles): $(OUT)/cost.json, which `make compare`'s report charts
cost: setup
	$(PYBIN)/phong-approx cost --out $(OUT)

# plain Python 3.11+, no bpy and no set-up: the zip in under a second (the tests validate it with Blender's tools)
addon:
	$${PYTHON:-python3} scripts/build_addon.py --out dist

clean:
	rm -rf $(OUT) dist build .pytest_cache
