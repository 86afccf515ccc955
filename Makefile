PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: venv test test-slow demo reproduce reproduce-code docs notebooks models clean bench

venv: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e ".[test,learn,dask]"
	@touch $(STAMP)

DOCS_STAMP := $(VENV)/.docs-installed

$(DOCS_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -c constraints.txt -e ".[test,learn,dask,docs]"
	@touch $(DOCS_STAMP)

NOTEBOOKS_STAMP := $(VENV)/.notebooks-installed

$(NOTEBOOKS_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -c constraints.txt -e ".[test,learn,dask,jupyter]"
	@touch $(NOTEBOOKS_STAMP)

# The tutorials in JupyterLab: jupytext opens each .py file as a notebook (its settings in a
# configuration folder of the venv's own, so the user's JupyterLab settings are left alone).
notebooks: $(NOTEBOOKS_STAMP)
	JUPYTER_CONFIG_DIR=$(VENV)/etc/jupyter-dragaware $(BIN)/jupytext-config \
		--settings-file $(VENV)/etc/jupyter-dragaware/labconfig/default_setting_overrides.json set-default-viewer python
	JUPYTER_CONFIG_DIR=$(VENV)/etc/jupyter-dragaware $(BIN)/jupyter lab --notebook-dir=docs/tutorials $(LAB_ARGS)

# The static site in out/site: the front page, the README as the guide's first page (its links
# rewritten for the site), the guide's pages, the tutorials executed, the
# results pages (results/ and experiments/results/ with their figures), the API reference.
# No MPLBACKEND here: the notebooks' kernel draws with its inline backend, so their figures are kept
# (under Agg, plt.show() draws nothing and the pages had no figure).
docs: $(DOCS_STAMP)
	sed -e 's#](docs/guide/#](#g' -e 's#](docs/tutorials/)#](../tutorials/01_quickstart.py)#g' -e 's#](docs/#](../#g' \
		-e 's#](experiments/results/README.md)#](../results/experiments/index.md)#g' \
		-e 's#](results/README.md)#](../results/paper/index.md)#g' \
		-e 's#\[the benchmarks\](benchmarks/README.md)#the benchmarks (`benchmarks/README.md` in the repository)#g' \
		README.md > docs/guide/index.md
	rm -rf docs/results && mkdir -p docs/results/paper/ocp_comparison docs/results/experiments
	cp results/README.md docs/results/paper/index.md && cp results/*.png docs/results/paper/
	cp results/ocp_comparison/*.png docs/results/paper/ocp_comparison/
	mkdir -p docs/results/paper/code && cp results/code/*.png docs/results/paper/code/
	cp experiments/results/README.md docs/results/experiments/index.md && cp experiments/results/*.png docs/results/experiments/
	env -u MPLBACKEND $(BIN)/mkdocs build --site-dir out/site
	$(BIN)/python -m pytest -q tests/test_docs_site.py

# The test files spread over the cores (at most 4), each file's tests in one process, so that a
# module's solved fixtures are built once.
test: venv
	$(BIN)/python -m pytest -q -n auto --maxprocesses 4 --dist loadfile

# The long checks `make test` leaves out (marked slow in tests/): a few minutes more.
test-slow: venv
	DRAGAWARE_SLOW=1 $(BIN)/python -m pytest -q -m slow

demo: venv
	$(BIN)/dragaware demo --out out/demo

# The paper's figures and our tables at the paper's evaluation size, into results/ (the tables with the OCP
# comparison are most of it: 546 s measured with the default 2 worker processes, 837 s with one).
reproduce: venv
	$(BIN)/dragaware reproduce --out results

# The same figures and tables as the paper's code has them (its sampler, bounded min-snap, the
# paper-code models, accelerated PGD at w = 1), into results/code/; no OCPs, a few minutes.
reproduce-code: venv
	$(BIN)/dragaware reproduce --profile code --out results/code

# The long job: both recipes' datasets and four networks each, into dragaware/data/models/ (planner-aware,
# the default) and dragaware/data/models/paper/ (the paper's: 200,000 flights, 1000 epochs); the wall
# times are in each folder's build.json.
models: venv
	$(BIN)/python -m dragaware.learned.bundle --workers 2 --work out/models

bench: venv
	$(BIN)/python benchmarks/rollout.py

clean:
	rm -rf $(VENV) out build *.egg-info
