# Entry points from a fresh clone with only Python 3.11: `make reproduce` (the main job), `make test`, `make demo`.
PYTHON ?= $(shell command -v python3.11 2>/dev/null || command -v python3)
VENV := .venv
STAMP := $(VENV)/.installed

.PHONY: reproduce demo test test-fast test-studies test-cluster test-without-torch lint bench mutation clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e '.[train,video,dev,cluster,console,export]'
	touch $(STAMP)

.venv: $(STAMP)

# the main job: the multi-seed study at its default size (three training seeds, 18.3-18.8 min measured on 2 cores,
# 26.6 min on a day the same machine ran its physics 37 % slower); the goals table with verdicts and intervals is its
# last output
reproduce: .venv
	$(VENV)/bin/bipedbc reproduce --seeds 0-2 --out runs/reproduce

demo: .venv
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(VENV)/bin/bipedbc demo --out runs/demo

test: .venv
	$(VENV)/bin/ruff check src tests examples experiments tools
	$(VENV)/bin/lint-imports
	$(VENV)/bin/python -m pytest -q -n 2 --dist loadgroup -m "not study and not cluster"

# whole multi-seed studies at the tiny size (two training seeds end to end, then a resumed rerun), a two-seed
# evaluation and the quick suite without PyTorch: ~14 min
test-studies: .venv
	$(VENV)/bin/python -m pytest -q -m study

# a real Ray cluster (a head and a worker node on 127.0.0.1) and a real PostgreSQL server: ~4 min
test-cluster: .venv
	$(VENV)/bin/python -m pytest -q -n 2 --dist loadgroup -m cluster

test-fast: .venv
	$(VENV)/bin/ruff check src tests examples experiments tools
	$(VENV)/bin/lint-imports
	$(VENV)/bin/python -m pytest -q -n 2 -m "not slow and not cluster"

# the core install alone (no bipedbc[train]: no PyTorch, no onnx) simulates and evaluates the shipped model
NOTORCH := .venv-notorch
test-without-torch:
	$(PYTHON) -m venv $(NOTORCH)
	$(NOTORCH)/bin/python -m pip install --quiet --upgrade pip
	$(NOTORCH)/bin/python -m pip install --quiet .
	! $(NOTORCH)/bin/python -c "import torch" 2>/dev/null
	cd /tmp && $(CURDIR)/$(NOTORCH)/bin/bipedbc simulate --controller bc --model pretrained \
		--push square:amp=20,width=0.1,start=1.0 --duration 2.5 --no-figure --out $(CURDIR)/runs/notorch/simulate
	cd /tmp && $(CURDIR)/$(NOTORCH)/bin/bipedbc evaluate --controllers frc,frc_i,bc,teleop --model pretrained --quick --eval-seeds 0 \
		--out $(CURDIR)/runs/notorch/evaluate

# mutation testing of the modules that decide results (not part of make test): from scratch, then
# docs/mutation.md (tools/mutation.py, configuration under [tool.mutmut] in pyproject.toml)
mutation: .venv
	$(VENV)/bin/python tools/mutation.py run

bench: .venv
	$(VENV)/bin/bipedbc bench --studies --out runs/bench.json

clean:
	rm -rf $(VENV) $(NOTORCH) runs mutants
