"""The warm worker's preload (pipeline/warm.py :data:`PRELOAD`): a child of the second worker
finds imported what the flow stage imports when it runs, so no flow recipe pays for
scipy.signal again (0.9 s of CPU a trial)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

# After PRELOAD, run the flow stage's functions that import inside their body (the
# Savitzky-Golay kinematics, the zero-phase low-pass) and print what they imported anew.
PROBE = """
import importlib, sys
import numpy as np
from pipeline.warm import PRELOAD
for name in PRELOAD:
    importlib.import_module(name)
before = set(sys.modules)
from pipeline.physics.body_kinematics import body_kinematics
from pipeline.physics.flow_inversion import complementary_velocity, integrate, low_pass
t = np.arange(600) / 120.0
x = np.stack([np.sin(t), np.cos(t), 0.1 * t], axis=1)
body_kinematics(t, x, t[10:-10])
i = integrate(x[:, :2], t)
low_pass(i, 120.0, 1.0)
complementary_velocity(i, np.abs(x[:, 0]), np.ones((t.size, 2)) / 2**0.5, 120.0)
print(" ".join(sorted(m for m in set(sys.modules) - before if not m.startswith("pipeline"))))
"""


def test_the_flow_stage_imports_nothing_the_worker_did_not_preload() -> None:
    r = subprocess.run(
        [sys.executable, "-c", PROBE], capture_output=True, text=True, cwd=REPO, check=True
    )
    assert r.stdout.split() == [], r.stdout
