# Lateral-line pipeline. The two commands: `make all` and `make test`.
#   make all RAW=raw PROCESSED=processed REPORTS=reports
# Every target that needs Python bootstraps .venv itself.

RAW ?= raw
PROCESSED ?= processed
REPORTS ?= reports
PYTHON ?= python3

VENV := .venv
STAMP := $(VENV)/.installed
PY := $(VENV)/bin/python
LLPIPE := $(VENV)/bin/llpipe

.PHONY: all install test lint bench clean synth
.DEFAULT_GOAL := all

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -e '.[dev]'
	touch $@

$(VENV): $(STAMP)
install: $(STAMP)

lint: $(STAMP)
	$(VENV)/bin/ruff check pipeline tests
	$(VENV)/bin/ruff format --check pipeline tests
	$(VENV)/bin/mypy pipeline

test: lint
	$(VENV)/bin/pytest; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "pytest collected no tests: failing"; exit 1; fi; exit $$rc

# The example campaign is written only when RAW has no campaign.toml.
$(RAW)/campaign.toml: | $(STAMP)
	$(LLPIPE) synth --output $(RAW)

synth: $(RAW)/campaign.toml

all: $(RAW)/campaign.toml

bench: $(STAMP)
	$(PY) -m pipeline.bench --reports $(REPORTS)

clean:
	rm -rf $(PROCESSED)/* $(REPORTS)/*
	git checkout -- $(PROCESSED)/README.md $(REPORTS)/README.md 2>/dev/null || true
