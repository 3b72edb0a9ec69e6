# One command for the main job (`make demo`) and one for the tests (`make test`).
# Each creates .venv and installs what it needs on a fresh machine (Python 3.11+).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
CORE := $(VENV)/.installed-core
FULL := $(VENV)/.installed-full

.PHONY: demo test bench lint clean

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

# the light install: simulator, controllers, envs, tuner (no torch)
$(CORE): pyproject.toml | $(VENV)/bin/python
	$(PY) -m pip install --quiet -e .
	touch $(CORE)

# everything the tests need: test tools, the RL extra (CPU torch, stable-baselines3),
# rl-zoo3 on the same hyperparameter files, tensorboard logs, Dask, ONNX export
$(FULL): pyproject.toml | $(VENV)/bin/python
	$(PY) -m pip install --quiet -e ".[test,rl,zoo,tb,dask,export]"
	touch $(FULL) $(CORE)

# the main job: the quick paper comparison (tune PID and cooperative alike with CMA-ES,
# 300 evaluations each, then compare them on 5 randomised plants); ~1 min on 2 cores
demo: $(CORE)
	$(PY) -m tuning.cli compare --budget 300 --eval-plants 5 --out runs/demo

# the suite on one worker per core (pytest-xdist), each test file on one worker, the
# longest files first (conftest.py: HEAVY_FIRST)
test: $(FULL)
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q -n auto --dist loadfile --no-loadscope-reorder

bench: $(FULL)
	$(PY) benchmarks/bench_plant.py
	$(PY) benchmarks/bench_eval.py
	$(PY) benchmarks/bench_fast.py
	$(PY) benchmarks/bench_envs.py
	$(PY) benchmarks/bench_tune.py
	$(PY) benchmarks/bench_journal.py
	$(PY) benchmarks/bench_protocol.py
	$(PY) benchmarks/bench_quick.py
	$(PY) benchmarks/bench_fit.py
	$(PY) benchmarks/bench_suggest.py
	$(PY) benchmarks/bench_agents.py
	$(PY) benchmarks/bench_policy.py

lint: $(FULL)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) build *.egg-info
	find . -name '*.nbi' -o -name '*.nbc' | xargs rm -f
