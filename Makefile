# Set-up and the two entry points of the README: `make demo` and `make test`.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEMO := demo

.PHONY: venv demo test test-fast bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# The CPU build of torch first, so nothing pulls a multi-GB CUDA build.
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[render,train,ray,view,stores,dev]'
	touch $(STAMP)

venv: $(STAMP)

demo: venv
	$(BIN)/demon-data render-scenes11 --n 12 --pairs-per-scene 6 --out $(DEMO)/scenes11 --seed 3
	$(BIN)/demon-data verify $(DEMO)/scenes11
	$(BIN)/demon-data stats $(DEMO)/scenes11
	$(BIN)/demon-data preview $(DEMO)/scenes11 --out $(DEMO)/scenes11-sheet.png
	$(BIN)/demon-data synth --n 64 --out $(DEMO)/synth --seed 1 --size 128x96
	$(BIN)/python -m demon_model.train --shards $(DEMO)/synth --size 128x96 --batch-size 4 --steps 50 --out $(DEMO)/run
	$(BIN)/python -m demon_model.evaluate --checkpoint $(DEMO)/run/last.pt --shards $(DEMO)/synth --iterations 0 --no-refine

# One test process per core; each module stays on one process (tests/conftest.py).
XDIST := -n auto --dist loadgroup

test: venv
	$(BIN)/pytest -q $(XDIST)

test-fast: venv
	$(BIN)/pytest -q $(XDIST) -m "not slow"

bench: venv
	$(BIN)/python bench/run.py

clean:
	rm -rf $(VENV) $(DEMO) .pytest_cache
