# OIL — two commands set everything up: `make demo` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
PYTEST_ARGS ?=

.PHONY: demo test bench lint serve clean mutation mutation-recheck mutation-sample mutation-score \
        vendor screenshots lint-js

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

## make demo [PORT=8000]: start the server on SQLite, import a sample building, upload simulated binds, keep serving
PORT ?=
demo: $(STAMP)
	$(PY) -m cli.demo $(if $(PORT),--port $(PORT),)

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

## make vendor: the web map's third-party files from npm (exact versions in package.json and
## package-lock.json) copied with their licences into the static folder, and their checksums
## into the manifest that tests/server/web/test_vendor.py checks (CI needs no npm; docs/ui.md)
WEB_VENDOR := server/web/static/vendor
AXE_VENDOR := tests/browser/vendor
vendor:
	npm ci --ignore-scripts --no-audit --no-fund
	rm -rf $(WEB_VENDOR) $(AXE_VENDOR)
	mkdir -p $(WEB_VENDOR)/leaflet/images $(WEB_VENDOR)/swagger-ui $(AXE_VENDOR)/axe-core
	cp node_modules/leaflet/dist/leaflet.js node_modules/leaflet/dist/leaflet.css \
	   node_modules/leaflet/LICENSE $(WEB_VENDOR)/leaflet/
	cp node_modules/leaflet/dist/images/*.png $(WEB_VENDOR)/leaflet/images/
	cp node_modules/swagger-ui-dist/swagger-ui-bundle.js node_modules/swagger-ui-dist/swagger-ui.css \
	   node_modules/swagger-ui-dist/swagger-ui-bundle.js.LICENSE.txt \
	   node_modules/swagger-ui-dist/favicon-32x32.png \
	   node_modules/swagger-ui-dist/LICENSE node_modules/swagger-ui-dist/NOTICE $(WEB_VENDOR)/swagger-ui/
	sed -i '/^\/\/# sourceMappingURL=/d' $(WEB_VENDOR)/swagger-ui/swagger-ui-bundle.js $(WEB_VENDOR)/leaflet/leaflet.js
	sed -i 's#/\*\# sourceMappingURL=[^*]*\*/##' $(WEB_VENDOR)/swagger-ui/swagger-ui.css
	cp node_modules/axe-core/axe.min.js node_modules/axe-core/LICENSE $(AXE_VENDOR)/axe-core/
	find $(WEB_VENDOR) $(AXE_VENDOR) -type f ! -name MANIFEST.sha256 | LC_ALL=C sort \
	  | xargs sha256sum > server/web/vendor.sha256

## make lint-js: tsc --checkJs over the page's modules (typescript pinned in package.json;
## needs npm, so not part of make lint)
lint-js:
	npm ci --ignore-scripts --no-audit --no-fund
	node_modules/.bin/tsc -p server/web/tsconfig.json

## make screenshots: a PNG per view of the web map in docs/ui/ (Chromium, the demo's data)
screenshots: $(STAMP)
	OIL_SCREENSHOTS=docs/ui $(PY) -m pytest tests/browser -q -p no:xdist

## make serve [PORT=8000]: `oil serve` on $$OIL_DATABASE_URL (default sqlite:///./oil.db)
serve: $(STAMP)
	$(VENV)/bin/oil serve $(if $(PORT),--port $(PORT),)

## make clean: the venv, caches, mutants, and the SQLite database with its side files and locks
clean:
	rm -rf $(VENV) .pytest_cache mutants
	rm -f oil.db oil.db-wal oil.db-shm oil.db-journal oil.db.writers.lock oil.db.migrate.lock
