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
	$(BIN)/troupe data synth --out $(DEMO_DIR)/demo_data --groups 10 --duration 20 --seed 0 --overwrite --quiet
	$(BIN)/troupe render $(DEMO_DIR)/demo_data --split test --out $(DEMO_DIR)/demo.mp4 --overwrite
	@echo "demo video: $(DEMO_DIR)/demo.mp4"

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

clean:
	rm -rf $(VENV) $(DEMO_DIR) .pytest_cache
