"""The example campaign's flow truth in the ring's plane, for the end-to-end flow tests.

The truth's flow at each ring is a world vector (``flow_x_m_s``, ``flow_y_m_s``,
``flow_z_m_s``: world x, y and up; docs/synth.md "Wave generator"). The wave arrives
obliquely, so it has an axial component (world x, -tan(35 deg) of the sway one) that enters
the ring plane through the hull's pitch and yaw, as the simulated field sees it
(pipeline/sim/recording.py turns the whole relative flow into body axes). What the ring sees
is therefore the ring-plane part of the *three*-component vector, R_wb^T (w_x, w_y, w_z)
restricted to body (y, z), not that of its (y, z) part alone (which misses sin(pitch) w_x
in heave: 5-9 % of the 0.6 Hz trials' relative acceleration, pitching 9-10 degrees rms).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def ring_plane(r_wb: npt.ArrayLike, world_xyz: npt.ArrayLike) -> np.ndarray:
    """Body (y, z) of world vectors (x, y, z): rows 1-2 of R_wb^T w, shape (T, 2).

    ``r_wb``: (T, 3, 3) body-to-world rotations; ``world_xyz``: (T, 3) in the same world axes.
    """
    r = np.asarray(r_wb, dtype=np.float64)
    w = np.asarray(world_xyz, dtype=np.float64)
    return np.asarray(np.einsum("tij,ti->tj", r, w)[:, 1:], dtype=np.float64)
