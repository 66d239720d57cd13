# eer-pipeline: the two set-up commands of the README.
#   make run   - virtual environment, install, whole pipeline on raw_data/ -> data/, reports/
#   make test  - same set-up (plus Chromium/poppler for the report tests), lint, test suite
SHELL := /bin/bash
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
APT_STAMP := $(VENV)/.system-deps-stamp

.PHONY: run repro test lint bench clean system-deps venv sample-fit

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test,numerics]"
	@touch $(STAMP)

venv: $(STAMP)

# Headless Chromium (HTML render test) and pdftoppm, from Debian's packages, when missing.
$(APT_STAMP):
	@mkdir -p $(VENV)
	@if ! command -v chromium >/dev/null || ! command -v pdftoppm >/dev/null; then \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq chromium poppler-utils >/dev/null; \
	fi
	@touch $(APT_STAMP)

system-deps: $(APT_STAMP)

run: $(STAMP)
	$(BIN)/eer run raw_data

# tests/data/sample_fit.json regenerated from the default fit of the sample campaign
sample-fit: run
	$(BIN)/python tests/data/make_sample_fit.py data/fit/params.json tests/data/sample_fit.json

# The same steps as DVC stages (unchanged stages skipped); dvc.yaml calls `eer`.
repro: $(STAMP)
	PATH="$(abspath $(BIN)):$$PATH" $(BIN)/dvc repro

lint: $(STAMP)
	$(BIN)/ruff check .

test: $(STAMP) $(APT_STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -n 2 --dist loadfile

bench: $(STAMP)
	for b in benchmarks/*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf data reports/index.html reports/report.pdf .pytest_cache
