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

test: venv
	$(BIN)/python -m pytest -q -n 2

bench: venv
	$(BIN)/python benchmarks/synth.py --out benchmarks/results/synth.json

clean:
	rm -rf $(VENV) $(DEMO_DIR) .pytest_cache
