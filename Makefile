# compax — two commands: `make demo` and `make test` (see README.md).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.compax-installed
CORES  ?= all

.PHONY: setup demo test bench lint screenshot clean

# (Re)install when pyproject.toml changes; the stamp keeps repeated runs fast.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

setup: $(STAMP)

# The benchmarks also need the bench extras (LAMMPS + MPICH for the packing peer run).
BENCH_STAMP := $(VENV)/.compax-bench-installed
$(BENCH_STAMP): pyproject.toml $(STAMP)
	$(BIN)/python -m pip install --quiet -e ".[test,bench]"
	touch $(BENCH_STAMP)

demo: setup
	$(BIN)/compax demo-data --config config/config.yaml
	$(BIN)/snakemake --cores $(CORES)
	@echo ""
	@echo "Report: $(CURDIR)/results/report/index.html"

test: setup
	$(BIN)/python -m pytest

# Every benchmark runs, even after one misses its target; the exit status says if any did.
bench: $(BENCH_STAMP)
	@status=0; for script in tests/benchmarks/bench_*.py; do \
		echo "== $$script"; $(BIN)/python $$script || status=1; done; exit $$status

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# Render the report in headless Chromium (Debian package `chromium`) to look at it.
screenshot:
	chromium --headless --no-sandbox --disable-gpu --disable-background-networking \
		--disable-component-update --disable-sync --no-first-run --hide-scrollbars \
		--window-size=1280,6000 --screenshot=$(CURDIR)/results/report-screenshot.png \
		file://$(CURDIR)/results/report/index.html
	@echo "Screenshot: $(CURDIR)/results/report-screenshot.png"

clean:
	rm -rf results .snakemake resources/demo
