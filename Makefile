# Two set-up commands (see README): `make demo` and `make test`.
# Each creates .venv if missing and installs the project into it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test venv clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test,view,cluster,sdpa]'
	$(BIN)/python scripts/compile_kernels.py
	touch $@

venv: $(VENV)/.installed

demo: venv
	$(BIN)/tiltrotor demo

test: venv
	$(BIN)/python -m pytest -n 2

clean:
	rm -rf $(VENV) build *.egg-info
