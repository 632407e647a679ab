# The two commands of the README, plus helpers. Every target creates the virtual
# environment first if it is missing or older than pyproject.toml.
VENV ?= .venv
PYTHON ?= python3
BIN := $(VENV)/bin
# torch is installed first, with the exact pin from pyproject.toml (the one place for
# versions), so that pip takes the CPU build on disk and never a multi-GB CUDA build.
TORCH_PIN := $(shell grep -o '"torch==[^"]*"' pyproject.toml | tr -d '"')
DEMO_DIR ?= out

.PHONY: venv demo test bench clean

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --disable-pip-version-check -q "$(TORCH_PIN)"
	$(BIN)/pip install --disable-pip-version-check -q -e ".[dev]"
	touch $@

venv: $(BIN)/.installed

demo: venv
	$(BIN)/troupe demo --out-dir $(DEMO_DIR) --dancers 8 --duration 20 --overwrite

# The browser tests need Debian's Chromium (playwright's own browser download cannot
# work here) and the glTF tests the Khronos validator (npm, into the venv); both are
# installed once, when missing. TROUPE_SKIP_BROWSER=1 skips Chromium and its tests.
GLTF_VALIDATOR := gltf-validator@2.0.0-dev.3.10
test: venv
	@[ "$$TROUPE_SKIP_BROWSER" = 1 ] || [ -x /usr/bin/chromium ] || \
		{ apt-get update -qq && apt-get install -y -qq --no-install-recommends chromium >/dev/null; }
	@[ -d $(VENV)/node/node_modules/gltf-validator ] || ! command -v npm >/dev/null || \
		npm install --prefix $(VENV)/node --no-audit --no-fund --silent $(GLTF_VALIDATOR)
	$(BIN)/python -m pytest -q -n 2

bench: venv
	$(BIN)/python benchmarks/synth.py --out benchmarks/results/synth.json
	$(BIN)/python benchmarks/train.py --out benchmarks/results/train.json
	$(BIN)/python benchmarks/generate.py --out benchmarks/results/generate.json
	$(BIN)/python benchmarks/kernels.py --out benchmarks/results/kernels.json
	$(BIN)/python benchmarks/memory.py --dancers 100 10000 --out benchmarks/results/memory.json
	$(BIN)/python benchmarks/evaluate.py --out benchmarks/results/evaluate.json
	$(BIN)/python benchmarks/render.py --out benchmarks/results/render.json
	$(BIN)/troupe data synth --out data/synth --groups 100 --seed 0 --quiet --overwrite
	$(BIN)/python benchmarks/quality.py --data data/synth --out benchmarks/results/quality.json \
		--markdown benchmarks/results/quality.md
	$(BIN)/python benchmarks/songs.py --data data/synth --out benchmarks/results/songs.json \
		--markdown benchmarks/results/songs.md

clean:
	rm -rf $(VENV) $(DEMO_DIR) .pytest_cache
