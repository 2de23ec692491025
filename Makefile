# OIL — two commands set everything up: `make demo` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
PYTEST_ARGS ?=

.PHONY: demo test bench lint serve clean mutation mutation-recheck mutation-sample mutation-score

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

## make demo: start the server on SQLite, import a sample building, upload simulated binds, keep serving
demo: $(STAMP)
	$(PY) -m cli.demo

## make test: the whole suite (SQLite and PostgreSQL; PostgreSQL tests skip outside CI if unreachable)
test: $(STAMP)
	$(PY) -m pytest -n 2 $(PYTEST_ARGS)

## make bench: benchmarks that print figures (not part of make test)
bench: $(STAMP)
	set -e; for f in bench/bench_*.py; do echo "== $$f"; $(PY) $$f; done

## make mutation [MODULE=oil/organic] [MUTANTS='oil.organic.voronoi.*'] [JOBS=2]: mutmut over the
## science core with the fast tests of each module (config: [tool.mutmut] in pyproject.toml;
## not part of make test; docs/testing.md), then the score per module and the survivors
MUTATION_MODULES := oil/organic oil/localize oil/routes oil/motion oil/matching
MODULE  ?=
JOBS    ?= 2
MUTANTS ?= $(if $(MODULE),$(subst /,.,$(MODULE)).*,)
# derandomised hypothesis (the same examples every run); numba off: mutmut's trampolines in
# oil/matching's jitted loops do not compile, and the loops are then mutated as Python
MUTMUT  := HYPOTHESIS_PROFILE=ci NUMBA_DISABLE_JIT=1 nice -n 10 $(VENV)/bin/mutmut
mutation: $(STAMP)
	$(MUTMUT) run --max-children $(JOBS) $(if $(MUTANTS),'$(MUTANTS)',)
	$(PY) tools/mutation_score.py $(or $(MODULE),$(MUTATION_MODULES))

## make mutation-recheck MODULE=oil/organic: re-run only the functions that had survivors
mutation-recheck: $(STAMP)
	$(MUTMUT) run --max-children $(JOBS) $$($(PY) tools/mutation_score.py --survivor-globs $(MODULE))
	$(PY) tools/mutation_score.py $(or $(MODULE),$(MUTATION_MODULES))

## make mutation-sample MODULE=oil/routes N=200 [SEED=17]: N of the module's unchecked mutants,
## drawn at random (when the whole module does not fit the time); the score says its sample
N    ?= 200
SEED ?= 17
mutation-sample: $(STAMP)
	$(MUTMUT) run --max-children $(JOBS) $$($(PY) tools/mutation_score.py --sample $(N) --seed $(SEED) $(MODULE))
	$(PY) tools/mutation_score.py $(or $(MODULE),$(MUTATION_MODULES))

## make mutation-score [MODULE=...]: print the scores of the last run again
mutation-score: $(STAMP)
	$(PY) tools/mutation_score.py $(or $(MODULE),$(MUTATION_MODULES))

## make lint: ruff (rules in pyproject.toml), the ruff formatter and mypy (strict for oil/ and client/)
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy oil client server cli

serve: $(STAMP)
	$(VENV)/bin/oil serve

clean:
	rm -rf $(VENV) .pytest_cache oil.db mutants
