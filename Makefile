# PaaS developer entry points. Quick start: `make demo`, `make test`.
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.installed

.PHONY: setup demo test lint bench schemas clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

setup: $(STAMP)

## The main job: compose.yaml's services under the local runner (`paas up`): one closed-loop scenario
## recorded to MCAP, its scores printed, example planner queries answered over Zenoh beside it.
demo: setup
	$(PY) -m paas.cli demo

## The whole suite: lint, format check, unit + contract + scenario tests.
test: setup lint
	$(PY) -m pytest -q

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

bench: setup
	$(PY) -m paas.cli bench planner

## Regenerate schemas/jsonschema/*.json from the msgspec definitions.
schemas: setup
	$(PY) -m schemas.jsonschema_export

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache *.egg-info
