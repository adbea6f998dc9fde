# Lateral-line pipeline. The two commands: `make all` and `make test`.
#   make all RAW=raw PROCESSED=processed REPORTS=reports
# Every target that needs Python bootstraps .venv itself. Per-log rules are generated from the
# campaign manifest (python -m pipeline.makerules) and included below.

RAW ?= raw
PROCESSED ?= processed
REPORTS ?= reports
PYTHON ?= python3
# extra options: e.g. SYNTH_ARGS='--duration-scale 0.2' CONTROL_SIM_ARGS='--quick' for a short run
SYNTH_ARGS ?=
CONTROL_SIM_ARGS ?=

# make splits words at spaces: refuse such folders at once (every llpipe stage takes them)
ifneq ($(words $(RAW) $(PROCESSED) $(REPORTS)),3)
$(error RAW, PROCESSED and REPORTS must not contain spaces (make cannot handle them); run the llpipe stages directly or use a symlink)
endif

VENV ?= .venv
STAMP := $(VENV)/.installed
LOCK_FILE := requirements.lock
# `make lock` runs this uv (a separate tool venv; docs/install.md says why uv)
UV_VERSION := 0.13.15
# V=1 prints every command in full; by default each recipe prints one line (pipeline.makeguard)
V ?= 0
Q := $(if $(filter 1,$(V)),,@)
PY := $(VENV)/bin/python
MANIFEST := $(RAW)/campaign.toml
RULES := $(PROCESSED)/.make/campaign.mk
# Surviving kills and parallel runs (docs/reliability.md): pipeline goals run in a sub-make
# holding a lock on PROCESSED; every recipe is journalled, so a target whose recipe was
# killed is rebuilt on the next run, and stale temporaries of killed writers are removed.
LOCK := $(PROCESSED)/.make/lock
JOURNAL := $(PROCESSED)/.make/journal
# The guard runs once per recipe: with the interpreter itself (resolved once; a version
# manager's python3 shim costs about 0.2 s a call: the venv's interpreter, a symlink to it,
# is resolved without starting one) and -S (no site-packages: it needs only the standard
# library and this checkout).
ifndef GUARD_PYTHON
GUARD_PYTHON := $(or $(realpath $(VENV)/bin/python),$(shell $(PYTHON) -c 'import sys; print(sys.executable)' 2>/dev/null),$(PYTHON))
endif
# (-c rather than -m: runpy's imports cost each recipe another 11 ms)
GUARD := $(GUARD_PYTHON) -S -c 'import sys; from pipeline.makeguard import main; sys.exit(main(sys.argv[1:]))'
LLPIPE = LLPIPE_V=$(V) $(GUARD) run $(JOURNAL) $@ -- $(VENV)/bin/llpipe

.PHONY: all install lock lint test test-latest bench validate validate-full validation-page clean synth ingest calibrate dynamic forces flow reports screenshots
.DEFAULT_GOAL := all
.DELETE_ON_ERROR:
# one line per recipe unless V=1 (the guard prints it; docs/cli.md "What make prints")
ifneq ($(V),1)
.SILENT:
endif

# Installs from the lock (requirements.lock: exact versions and hashes of every runtime, dev and
# build dependency, for every supported Python; `make lock` regenerates it, docs/install.md):
# pip checks every hash and installs nothing the lock does not name (--no-deps), the package
# itself goes in editable without build isolation (whose back-end would be unpinned), and
# `pip check` proves the lock is complete. A changed lock or pyproject.toml makes a new .venv.
# The package is installed editable, so pip compiles none of its bytecode; compileall writes it
# even where PYTHONDONTWRITEBYTECODE is set, which would otherwise have every interpreter (the
# guard of each recipe, the warm worker) compile the modules it imports again.
$(STAMP): pyproject.toml $(LOCK_FILE)
	@echo "install  $(VENV) from $(LOCK_FILE)"
	$(Q)if [ -f $(VENV)/pyvenv.cfg ]; then rm -rf $(VENV); fi
	$(Q)$(PYTHON) -m venv $(VENV)
	$(Q)$(VENV)/bin/pip install -qq --no-deps --require-hashes -r $(LOCK_FILE)
	$(Q)$(VENV)/bin/pip install -qq --no-deps --no-build-isolation -e .
	$(Q)$(VENV)/bin/pip check >/dev/null || { $(VENV)/bin/pip check; exit 1; }
	$(Q)$(PY) -m compileall -q pipeline
	$(Q)touch $@

$(VENV): $(STAMP)
install: $(STAMP)

# The lock, regenerated from pyproject.toml's ranges (and requirements-build.in) by uv: one
# universal file for every supported Python (--universal, --python-version 3.11), one version
# of each package for all of them (--fork-strategy fewest), with the hashes of every file.
lock:
	$(Q)$(PYTHON) -m venv .venv-lock
	$(Q).venv-lock/bin/pip install --quiet uv==$(UV_VERSION)
	$(Q).venv-lock/bin/uv pip compile --quiet pyproject.toml requirements-build.in --extra dev \
	    --universal --python-version 3.11 --fork-strategy fewest --generate-hashes \
	    --custom-compile-command "make lock" --output-file $(LOCK_FILE)
	@echo "lock  $(LOCK_FILE) written: review its diff and commit it with the reason"

# The newest releases pyproject.toml's ranges admit, in a venv of their own (.venv-latest; not
# in CI): the whole suite on them, so that an upgrade of the lock is a decision made on evidence.
test-latest:
	$(Q)$(PYTHON) -m venv .venv-latest
	$(Q).venv-latest/bin/pip install --quiet --upgrade pip
	$(Q).venv-latest/bin/pip install --quiet --upgrade --upgrade-strategy eager -e '.[dev]'
	$(Q).venv-latest/bin/pip list --format=freeze | grep -v '^-e' > .venv-latest/versions.txt
	$(Q)LLPIPE_UNLOCKED=1 $(MAKE) --no-print-directory VENV=.venv-latest STAMP=.venv-latest/versions.txt test

lint: $(STAMP)
	$(VENV)/bin/ruff check pipeline tests
	$(VENV)/bin/ruff format --check pipeline tests
	$(VENV)/bin/mypy pipeline

# A plain `pytest` leaves out the slow end-to-end tests; `make test` runs all, on every core
# (pytest-xdist, --dist loadgroup: each file's tests on one worker, so its fixtures are built
# once, unless a file splits itself into groups; the costliest first, in tests/conftest.py's
# order, not xdist's default by number of tests; campaigns shared by the workers,
# tests/shared_fixtures.py);
# the twelve slowest tests are listed at the end, where a speed-up must start.
# The lint runs beside pytest, niced (mypy alone, cold, costs about 20 s of one core: it fills
# the cores pytest leaves idle near its end); its output is printed after pytest's and either
# failure fails `make test`.
PYTEST_JOBS ?= auto
test: $(STAMP)
	lint_log=$$(mktemp); \
	nice -n 10 $(MAKE) --no-print-directory -f $(firstword $(MAKEFILE_LIST)) VENV=$(VENV) STAMP=$(STAMP) lint >$$lint_log 2>&1 & lint=$$!; \
	$(VENV)/bin/pytest -m "" -n $(PYTEST_JOBS) --dist loadgroup --no-loadscope-reorder --durations=12; rc=$$?; \
	wait $$lint; lint_rc=$$?; echo "--- make lint"; cat $$lint_log; rm -f $$lint_log; \
	if [ $$lint_rc -ne 0 ]; then echo "make lint failed (above)"; fi; \
	if [ $$rc -eq 5 ]; then echo "pytest collected no tests: failing"; exit 1; fi; \
	if [ $$rc -eq 0 ]; then exit $$lint_rc; fi; exit $$rc

# The example campaign is written only when RAW has no campaign.toml.
$(MANIFEST): | $(STAMP)
	$(LLPIPE) synth --output $(RAW) $(SYNTH_ARGS)

synth: $(MANIFEST)

# Outputs follow the code: the stamp is named after the hash of the package's source
# (pipeline/codehash.py, standard library only), and every generated rule depends on it, so a
# change of the code rebuilds what the older code wrote. CODE_HASH=... overrides it (tests).
# The lock's guard computes it once, while the warm worker imports, and puts it in the
# environment of the sub-make (whose restart after the rules are regenerated keeps it).
ifneq ($(LLPIPE_LOCKED),)
ifndef CODE_HASH
CODE_HASH := $(shell $(GUARD_PYTHON) -S -m pipeline.codehash)
export CODE_HASH
endif
endif
CODE_STAMP := $(PROCESSED)/.make/code-$(CODE_HASH).stamp
# The rule generator, the layout, the manifest parser and its name rule, and the output checks
# the generator uses: touching one regenerates the rules (the rules do not depend on
# CODE_STAMP: make would remake it even under -n).
RULE_SOURCES ?= pipeline/makerules.py pipeline/layout.py pipeline/config.py pipeline/names.py \
	pipeline/io/atomic.py

$(CODE_STAMP):
	mkdir -p $(@D)
	rm -f $(@D)/code-*.stamp
	touch $@

$(RULES): $(MANIFEST) $(RULE_SOURCES) | $(STAMP)
	$(PY) -m pipeline.makerules --campaign $(MANIFEST) --processed $(PROCESSED) \
	    --reports $(REPORTS) --output $@

# Pipeline goals need the generated rules; others (test, clean, ...) must not synthesise.
# The lines a pipeline goal ends with (docs/cli.md "What make prints"), after the sub-make and
# still under its lock (a make waiting for the lock would clear what the summary reads), and
# not under -n, -q or -t (make runs a recipe line that names $(MAKE) even then).
ifeq ($(findstring n,$(firstword -$(MAKEFLAGS)))$(findstring q,$(firstword -$(MAKEFLAGS)))$(findstring t,$(firstword -$(MAKEFLAGS))),)
SUMMARY = && $(PY) -m pipeline.make_summary --processed $(PROCESSED) --reports $(REPORTS)
endif
PIPELINE_GOALS := all ingest calibrate dynamic forces flow reports
ifeq ($(LLPIPE_LOCKED),)
# Outer make: wait for the lock (one message if another make holds it), clean up after a
# killed run, start the warm worker that runs the recipes' llpipe commands without paying for
# the imports each time (pipeline/warm.py; LLPIPE_COLD=1 starts every command cold), then run
# the goal in a sub-make that inherits the lock.
$(filter $(PIPELINE_GOALS),$(or $(MAKECMDGOALS),all)):
	@$(GUARD) lock $(LOCK) --sweep $(PROCESSED) $(REPORTS) --warm $(VENV) --code-hash -- \
	    sh -c '$(MAKE) --no-print-directory LLPIPE_LOCKED=1 GUARD_PYTHON=$(GUARD_PYTHON) $@ \
	    $(SUMMARY)'
else
ifneq ($(filter $(PIPELINE_GOALS),$(or $(MAKECMDGOALS),all)),)
include $(RULES)
endif

ingest: $(INGEST_TARGETS)
calibrate: $(CALIBRATION_TARGETS)
# the calibrations first: every dynamic waits for one, so make -j starts them before the trials
dynamic: $(CALIBRATION_TARGETS) $(DYNAMIC_TARGETS)
forces: $(CALIBRATION_TARGETS) $(FORCES_TARGETS)
flow: $(CALIBRATION_TARGETS) $(FLOW_TARGETS)
reports: $(REPORT_TARGETS)
all: ingest calibrate dynamic forces flow reports
endif

# BENCH_ARGS=--long adds the 10 M-message ingest memory point (about 4 min more)
BENCH_ARGS ?=
bench: $(STAMP)
	$(PY) -m pipeline.bench --reports $(REPORTS) $(BENCH_ARGS)

# The ensemble validation of the stated uncertainties (docs/validation.md): one short drawn
# campaign per seed under VALIDATE_OUT/members, the coverage tables and figure in VALIDATE_OUT.
VALIDATE_SEEDS ?= 0-3
VALIDATE_OUT ?= $(REPORTS)/validation
VALIDATE_JOBS ?=
validate: $(STAMP)
	nice $(VENV)/bin/llpipe validate --seeds $(VALIDATE_SEEDS) --output $(VALIDATE_OUT) \
	    $(if $(VALIDATE_JOBS),--jobs $(VALIDATE_JOBS))

# The full ensemble (docs/validation.md "The full ensemble"): 30 members, the fewest for the
# per-decile tables, on every core; its figure goes to docs/figures/validation-full.png.
VALIDATE_FULL_SEEDS ?= 0-29
VALIDATE_FULL_OUT ?= $(REPORTS)/validation-full
validate-full: $(STAMP)
	nice $(VENV)/bin/llpipe validate --seeds $(VALIDATE_FULL_SEEDS) --output $(VALIDATE_FULL_OUT) \
	    $(if $(VALIDATE_JOBS),--jobs $(VALIDATE_JOBS))

# The validation page (docs/reports.md "Validation page"): an accuracy check, the only page that
# reads RAW/truth/ (a simulated campaign's), never a stage; run it after `make all`. It refreshes
# the index so that the index links it.
validation-page: $(STAMP)
	$(PY) -m pipeline.validation.truth_page --campaign $(MANIFEST) --processed $(PROCESSED) \
	    --reports $(REPORTS)
	$(VENV)/bin/llpipe report --campaign $(MANIFEST) --processed $(PROCESSED) --reports $(REPORTS) >/dev/null

# The HTML pages under REPORTS rendered by headless Chromium into REPORTS/screenshots/*.png.
screenshots: $(STAMP)
	$(PY) -m pipeline.report.screenshots --reports $(REPORTS) $(if $(CHROMIUM),--chromium $(CHROMIUM))

clean:
	rm -rf $(PROCESSED)/* $(PROCESSED)/.make $(REPORTS)/*
	git checkout -- $(PROCESSED)/README.md $(REPORTS)/README.md 2>/dev/null || true
