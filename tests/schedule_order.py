"""The order ``tests/conftest.py`` starts the xdist work units in (its own module, not in
conftest.py: several test folders have a conftest, so ``from conftest import`` may find
another one)."""

#: the costliest work units (xdist groups: a file, or a group its tests name), costliest
#: first, from the durations the last CI printed (seconds on a quiet 2-core machine: the
#: fixture's campaign and the tests after it). Only an order: a unit missing here (or a stale
#: entry) costs wall time, never a result.
COSTLIEST = (
    "tests/test_make_faults.py",  # three make all (44-53 s each)
    # make all on 17 logs (58 s), a rebuild, a re-run; tests/test_end_to_end_flow.py's reads
    "e2e-clean",
    # make all on 9 logs for tests/test_end_to_end_absolute.py (its tests are in this group,
    # tests/shared_fixtures.py ABSOLUTE_CLEAN), then the replays of 7 trials
    "online-absolute",
    "online-counts",  # make forces on 9 logs, then replays of 7 trials (31-37 s per test)
    "online-float32",
    "tests/test_realistic_uncertainty.py",  # the full-length campaign's forces (41 s)
    "tests/test_validate.py",  # two ensemble members (39 s)
    "tests/test_end_to_end_float32.py",  # make forces on 17 logs (31 s)
)
