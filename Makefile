# EventRadar: `make demo` runs the main job, `make test` runs lint + the test suite.
# Both create or refresh .venv on their own. torch is pinned to the CPU build that these
# machines carry on disk (pip takes it locally); it is installed before the project so that
# the `torch>=2.3` range in pyproject.toml is already satisfied and nothing large is fetched.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
TORCH  := torch==2.13.0

.PHONY: demo test lint format bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet $(TORCH)
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	OMP_NUM_THREADS=1 $(VENV)/bin/eventradar demo --overwrite

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(PY) -m pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check --fix .
	$(VENV)/bin/ruff format .

bench: $(STAMP)
	$(VENV)/bin/eventradar bench

clean:
	rm -rf $(VENV) build *.egg-info
