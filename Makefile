# Two commands do all set-up on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin

.PHONY: demo test bench run clean

$(BIN)/python:
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "$(PYTHON) not found; set PYTHON=python3 (3.11)"; exit 2; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q -e .
	@touch $@

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q -e ".[test]"
	@touch $@ $(VENV)/.installed

demo: $(VENV)/.installed
	$(BIN)/chelonia demo

# any chelonia command from the venv: make run ARGS="runs"
run: $(VENV)/.installed
	$(BIN)/chelonia $(ARGS)

# formatted by ruff: the application and the tests written to it (the libraries follow once their branches land)
FORMATTED := chelonia tests/test_import_contract.py tests/test_kinematics.py tests/test_env_protocol.py tests/test_citations.py

test: $(VENV)/.installed-test
	$(BIN)/ruff check .
	$(BIN)/ruff format --check $(FORMATTED)
	$(BIN)/mypy
	@echo "compiling the simulator's kernels once (numba caches them), before the test processes start"
	$(BIN)/python -c "from learning.sim.crawler import compile_kernels; compile_kernels()"
	$(BIN)/python -m pytest -q -n 2 --dist loadfile

bench: $(VENV)/.installed-test
	$(BIN)/python benchmarks/run.py

clean:
	rm -rf $(VENV) build *.egg-info
