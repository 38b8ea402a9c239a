# driftlib: `make reproduce` runs the whole study, `make test` the test suite.
# Both build the virtual environment from environment.txt first.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
ARGS   ?=
# Test processes: 2 is the CI machine's cores; auto uses every core, 0 runs the suite in this process.
TEST_WORKERS ?= 2

.PHONY: venv reproduce test lab twin clean

venv: $(VENV)/.installed

$(VENV)/.installed: environment.txt pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r environment.txt
	# This checkout, installed editable (pyproject.toml): `import driftlib` and the `driftlib` command.
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	$(PY) -m ipykernel install --sys-prefix --name python3 --display-name "Python 3 (driftlib)" > /dev/null
	touch $@

reproduce: venv  ## the full reproduction on the embedded default study (ARGS="--smoke" etc.)
	$(PY) -m driftlib reproduce $(ARGS)

test: venv  ## the test suite, doctests and the notebook smoke run
	$(PY) -m pytest -n $(TEST_WORKERS) --dist worksteal $(ARGS)

lab: venv  ## the workbook in JupyterLab, with the project's kernel
	$(VENV)/bin/jupyter lab notebooks/

twin: venv  ## regenerate the embedded default study
	$(PY) -m driftlib twin --out data/default --seed 0

clean:
	rm -rf $(VENV) .pytest_cache
