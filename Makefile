# pendjax: the two commands of the README are `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= out

.PHONY: run test test-fast browser maps bench notebooks figures clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,cluster,notebooks,explorer]'
	touch $(STAMP)

## run: set up, build the default atlas, print what it found and write the plots to $(OUT)/
run: $(STAMP)
	$(PY) scripts/main_job.py --out $(OUT)

## test: set up, lint (ruff, the import-linter layer contracts) and run the whole test suite,
## one pytest worker per core (pytest-xdist; a test file stays on one worker, sharing its fixtures)
test: $(STAMP) browser maps
	$(VENV)/bin/ruff check .
	$(VENV)/bin/lint-imports
	$(PY) -m pytest -q -n auto --dist loadfile --durations=25

## maps: a pytest worker maps memory regions by the ten thousand (16 600 after a minute of the
## region tests); past the kernel's vm.max_map_count (65 530 by default) XLA:CPU's compiler
## aborts or segfaults late in the suite. Raised to 262 144 as root, else a warning.
maps:
	@if [ "$$(cat /proc/sys/vm/max_map_count 2>/dev/null || echo 262144)" -lt 262144 ]; then \
	  if [ "$$(id -u)" = 0 ] && sysctl -w vm.max_map_count=262144 >/dev/null 2>&1; then :; else \
	    echo "make: vm.max_map_count is below 262144 (needs root): the suite may crash late in XLA"; \
	  fi; \
	fi

## test-fast: skip the tests marked slow
test-fast: $(STAMP) browser maps
	$(PY) -m pytest -q -n auto --dist loadfile -m "not slow"

## browser: headless Chromium and its driver for the explorer's browser tests (Debian's packages,
## installed as root when missing; without root or apt-get those tests are skipped, saying why)
browser:
	@if ! command -v chromium >/dev/null 2>&1 || ! command -v chromedriver >/dev/null 2>&1; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver; \
	  else \
	    echo "make: chromium/chromedriver missing (needs root and apt-get): browser tests will be skipped"; \
	  fi; \
	fi

## bench: the benchmarks of scripts/ (numbers go in the README; bench_scale.py takes 20 minutes to an hour, by the machine's speed)
bench: $(STAMP)
	mkdir -p $(OUT)
	$(PY) scripts/bench_equilibria.py
	$(PY) scripts/bench_region.py
	$(PY) scripts/bench_scale.py --json $(OUT)/bench_scale.json
	$(PY) scripts/bench_lookup.py
	$(PY) scripts/bench_export_c.py
	$(PY) scripts/bench_compile.py --atlas --json $(OUT)/bench_compile.json

## notebooks: regenerate notebooks/*.ipynb from their jupytext .py sources (no outputs)
notebooks: $(STAMP)
	$(VENV)/bin/jupytext --to ipynb notebooks/*.py

## figures: run every notebook at full size: PNG/CSV in $(OUT)/figures, executed notebooks in $(OUT)/notebooks
figures: $(STAMP)
	$(PY) scripts/reproduce_figures.py --out $(OUT)/figures --executed $(OUT)/notebooks

clean:
	rm -rf $(VENV) $(OUT) atlas/*.h5 atlas/*.h5.part .jax_cache
