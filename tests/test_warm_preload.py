"""The warm worker's preload (pipeline/warm.py :data:`PRELOAD`): a child of the second worker
finds imported what the flow stage and the figure recipes import when they run, so no such
recipe pays for scipy.signal (0.9 s of CPU a trial) or matplotlib (0.45 s a figure recipe)
again."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

#: the packages whose import costs a recipe a noticeable time
HEAVY = ("scipy", "matplotlib", "pandas", "pyarrow", "numpy")

# After PRELOAD, run what imports inside a function body (the flow's Savitzky-Golay
# kinematics and zero-phase low-pass; a figure's PNG and SVG) and print the heavy modules
# that this imported anew.
PROBE = f"""
import importlib, sys
import numpy as np
from pipeline.warm import PRELOAD
for name in PRELOAD:
    importlib.import_module(name)
before = set(sys.modules)
from pipeline.physics.body_kinematics import body_kinematics
from pipeline.physics.flow_inversion import complementary_velocity, integrate, low_pass
from pipeline.report.style import figure_bytes, new_figure
t = np.arange(600) / 120.0
x = np.stack([np.sin(t), np.cos(t), 0.1 * t], axis=1)
body_kinematics(t, x, t[10:-10])
i = integrate(x[:, :2], t)
low_pass(i, 120.0, 1.0)
complementary_velocity(i, np.abs(x[:, 0]), np.ones((t.size, 2)) / 2**0.5, 120.0)
fig, ax = new_figure()
ax.plot(t, x[:, 0])
figure_bytes(fig, "png")
figure_bytes(fig, "svg")
new = set(sys.modules) - before
print(" ".join(sorted(m for m in new if m.split(".")[0] in {HEAVY!r})))
"""


def test_flow_and_figures_import_nothing_heavy_the_worker_did_not_preload() -> None:
    r = subprocess.run(
        [sys.executable, "-c", PROBE], capture_output=True, text=True, cwd=REPO, check=True
    )
    assert r.stdout.split() == [], r.stdout
