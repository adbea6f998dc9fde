"""The hull-flow model: the surface pressure of the hull in cross flow and the force it makes.

One model serves the example campaign (:mod:`pipeline.sim.field`, :mod:`pipeline.sim.motion`)
and the control study (:mod:`pipeline.sim.lateral_line`, :mod:`pipeline.sim.sway`). Two
settings (docs/synth.md "Hydrodynamics", docs/errata.md items 3, 4 and 8):

``measured`` (the default). For a ring standing for a strip of length l, with the fluid
acceleration dU/dt at the hull, the hull's velocity relative to the fluid v_rel = v - U and its
rate dv_rel/dt = dv/dt - dU/dt, all in the ring plane (body y, z), and gamma the module azimuth
with outward normal n = (sin gamma, cos gamma):

    P(gamma) = -rho R [dU/dt - C_a dv_rel/dt] . n                     (potential flow)
               + (rho C_d / pi) |v_rel|^2 sum_n s_n cos n (gamma - psi)   (separated flow)
               + lift,

- the first term is the ambient pressure gradient of the accelerating flow, -rho dU/dt . x
  (the Froude-Krylov pressure), plus the disturbance potential's -rho dphi/dt on the surface,
  phi = -C_a R^2 (dv_rel . x) / r^2 for C_a = 1 (potential flow). It integrates to
  F = (rho pi R^2 l) dU/dt - m_a dv_rel/dt with m_a = C_a rho pi R^2 l: (rho V + m_a) dU/dt
  on a held hull, -m_a dv/dt on the hull accelerating in still water;
- the second term is a measured steady separated-flow Cp(theta) (Achenbach 1968, tabulated in
  ``pipeline/data/hydrodynamics.toml``), theta = gamma - psi from the upstream stagnation point
  at the direction psi = atan2(v_y, v_z) of v_rel, expanded to N = 8 cosine modes with shape
  s_n = c_n / c_1, scaled so that mode 1 carries the drag -(rho/2) C_d D l |v_rel| v_rel;
- at low KC the flow separates only partly: with w = min(1, C_d(KC) / C_d,steady) the
  separated share, the attached share 1 - w keeps the potential-flow quasi-steady pressure
  (rho/2) |v_rel|^2 (1 - 4 sin^2 theta), whose only non-constant part is the force-free
  rho |v_rel|^2 cos 2 theta (S(25)'s steady term): a_2, b_2 += (1 - w) rho |v|^2 (cos, sin) 2 psi;
- the lift is a mode-1 term across v_rel, F_L = (rho/2) C_l D l v_y^2 along the side (body +z
  by default) with sway part -(rho/2) C_l D l v_y v_z, so perpendicular to v_rel; in an
  oscillating flow it is at twice the flow frequency and breaks the top/bottom symmetry;
- C_d, C_a = C_m - 1 and C_l come from the oscillatory-flow tables against the disturbance's
  Keulegan-Carpenter number KC = U_m T / D (Sarpkaya 1976; Williamson 1985); without a KC (a
  steady or unknown flow) C_d is the Cp table's own (1.14), C_a the potential-flow 1 and C_l 0;
- C_d and C_l are scaled by the end-effect factor C_d(L/D) / C_d(2-D) of a finite cylinder
  (Hoerner 1965): 0.62 for L/D = 5.6; C_a by the 3-D added-mass factor k_2(L/D) of a prolate
  spheroid of the same L/D (Lamb 1932 art. 373): 0.909;
- below KC = 1 the drag is the attached-flow Stokes-Wang drag, C_d = C_d(1) / KC (it grows
  as 1/KC at fixed beta; Wang 1968, Sarpkaya 1986), and a share of the drag is skin friction
  (half of the attached-flow drag in the Stokes-layer solution, 2 % of separated-flow drag,
  by the attached share): it is in the strip force (:meth:`HullFlow.segment_force`, the
  dynamics) but in no pressure, so the field's drag modes carry (1 - friction) of C_d and
  the field integrates to :meth:`HullFlow.pressure_force`.

``source``: the source's S(24)/S(27) as corrected in docs/errata.md items 3-4, kept so that a user
can see what the correction changes: no Froude-Krylov term, m_a = 0.1 m (C_a = 0.1), White's
C_d(Re) = 1 + 10 Re^(-2/3), the S(27) shape s = (1, 1) plus a force-free wake mode
s_3 = 0.2 (the campaign's), no lift and no end effect.

As Fourier coefficients (P = sum a_n cos n gamma + b_n sin n gamma):

    a_1 = -rho R (f_k dU_z - C_a dv_z) + k s_1 cos psi - q v_y^2
    b_1 = -rho R (f_k dU_y - C_a dv_y) + k s_1 sin psi + q v_y v_z
    a_n = k s_n cos n psi,  b_n = k s_n sin n psi     (n >= 2)

with k = rho (1 - friction) C_d |v|^2 / pi, q = side rho C_l / pi and f_k = 1 (measured) or 0
(source). By :func:`pipeline.physics.forces.ring_force` (F_y = -pi R l b_1, F_z = -pi R l a_1)
this is exactly :meth:`HullFlow.pressure_force`, the strip force minus its skin friction.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, replace
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from pipeline.physics.flow import WATER_KINEMATIC_VISCOSITY_M2_S, drag_coefficient, reynolds

FloatArray = npt.NDArray[np.float64]

MEASURED, SOURCE = "measured", "source"
#: The selectable hydrodynamics settings, the default first.
HYDRODYNAMICS = (MEASURED, SOURCE)

#: m_a / m of the source (S(24)): C_a = 0.1 for a neutrally buoyant hull.
SOURCE_ADDED_MASS_COEFFICIENT = 0.1
#: Force-free wake mode of the source setting (s_3, relative to the drag mode).
SOURCE_WAKE_MODE = 0.2


@dataclass(frozen=True)
class HydroTables:
    """The measured data of ``pipeline/data/hydrodynamics.toml``.

    Attributes:
        added_mass_coefficient: potential-flow C_a [-].
        theta_deg: Cp table angles from the stagnation point [deg].
        cp: Cp at those angles [-].
        n_modes: cosine modes kept of the Cp expansion.
        kc: Keulegan-Carpenter numbers of the oscillatory-flow table [-].
        cd: C_d at those KC [-].
        cm: C_m at those KC [-].
        cl: C_l (twice-frequency lift amplitude) at those KC [-].
        l_over_d: L/D of the end-effect table [-].
        cd_finite: C_d of the finite cylinder at those L/D [-].
        cd_2d: C_d of the infinite cylinder in the same data [-].
        lift_side: +1 (lift towards body +z) or -1.
        ca_l_over_d: L/D of the 3-D added-mass table [-].
        ca_factor: k_2(L/D) of a prolate spheroid at those L/D [-].
        kc_switch: KC below which C_d follows the Stokes-Wang 1/KC law [-].
        friction_attached: skin-friction share of attached-flow (Stokes-Wang) drag [-].
        friction_separated: skin-friction share of separated-flow drag [-].
    """

    added_mass_coefficient: float
    theta_deg: FloatArray
    cp: FloatArray
    n_modes: int
    kc: FloatArray
    cd: FloatArray
    cm: FloatArray
    cl: FloatArray
    l_over_d: FloatArray
    cd_finite: FloatArray
    cd_2d: float
    lift_side: float
    ca_l_over_d: FloatArray
    ca_factor: FloatArray
    kc_switch: float
    friction_attached: float
    friction_separated: float

    def added_mass_factor(self, length_over_diameter: float) -> float:
        """k_2(L/D) / k_2(2-D): the 3-D correction of the sectional added mass [-].

        Linear interpolation of the table; towards 1 linearly in D/L beyond its last point.
        """
        x = float(length_over_diameter)
        if x >= self.ca_l_over_d[-1]:
            w = self.ca_l_over_d[-1] / x
            return float(w * self.ca_factor[-1] + (1.0 - w))
        return float(np.interp(x, self.ca_l_over_d, self.ca_factor))

    def drag_at(self, kc: float) -> float:
        """C_d(KC) [-]: the oscillatory table, C_d(kc_switch) kc_switch / KC below kc_switch.

        Below the switch the flow is attached and the drag the Stokes-Wang viscous drag,
        which grows as 1/KC at fixed beta (hydrodynamics.toml [low_kc]).
        """
        k = float(kc)
        table = float(np.interp(max(k, self.kc_switch), self.kc, self.cd))
        if k >= self.kc_switch:
            return table
        return table * self.kc_switch / max(k, 1e-9)

    def attached_share(self, kc: float | None) -> float:
        """1 - w: the share of the quasi-steady field that stays attached [-].

        w = C_d(KC) / C_d,steady of the oscillatory table, taken at KC >= kc_switch (below it
        the flow is fully in the Stokes-Wang regime and the share is that at the switch).
        """
        if kc is None:
            return 0.0
        table = float(np.interp(max(float(kc), self.kc_switch), self.kc, self.cd))
        return max(0.0, 1.0 - table / self.cd_steady)

    def friction_share(self, kc: float | None) -> float:
        """Skin-friction share of the drag, by the attached share [-] (no port sees it)."""
        a = self.attached_share(kc)
        return a * self.friction_attached + (1.0 - a) * self.friction_separated

    def cp_at(self, theta_rad: npt.ArrayLike) -> FloatArray:
        """Cp(theta) by linear interpolation of the table, symmetric and 2 pi periodic [-]."""
        t = np.degrees(np.abs(np.angle(np.exp(1j * np.asarray(theta_rad, dtype=np.float64)))))
        return np.asarray(np.interp(t, self.theta_deg, self.cp), dtype=np.float64)

    @property
    def cp_modes(self) -> FloatArray:
        """Cosine coefficients c_0..c_N of the tabulated Cp(theta) (exact for the polyline)."""
        return cosine_modes(self.theta_deg, self.cp, self.n_modes)

    @property
    def cd_steady(self) -> float:
        """C_d of the Cp table, pi c_1 / 2 [-] (pressure drag)."""
        return float(math.pi * self.cp_modes[1] / 2.0)

    def end_factor(self, length_over_diameter: float) -> float:
        """C_d(L/D) / C_d(2-D) of a finite cylinder (1 beyond the table's largest L/D...)."""
        x = float(length_over_diameter)
        if x >= self.l_over_d[-1]:
            # towards the 2-D value: linear in D/L between the last point and D/L = 0
            last = float(self.cd_finite[-1])
            w = self.l_over_d[-1] / x
            return float((w * last + (1.0 - w) * self.cd_2d) / self.cd_2d)
        return float(np.interp(x, self.l_over_d, self.cd_finite) / self.cd_2d)

    def oscillatory(self, kc: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(C_d, C_m, C_l) at KC, linear interpolation, clamped to the table's ends [-]."""
        k = np.asarray(kc, dtype=np.float64)
        return (
            np.asarray(np.interp(k, self.kc, self.cd), dtype=np.float64),
            np.asarray(np.interp(k, self.kc, self.cm), dtype=np.float64),
            np.asarray(np.interp(k, self.kc, self.cl), dtype=np.float64),
        )


def cosine_modes(theta_deg: npt.ArrayLike, values: npt.ArrayLike, n_modes: int) -> FloatArray:
    """Cosine coefficients c_0..c_N of the even, 2 pi periodic polyline through the points.

    ``values`` at ``theta_deg`` in [0, 180] (increasing, both ends included); the polyline is
    integrated exactly, segment by segment:
    c_0 = (1/pi) int_0^pi f dt, c_n = (2/pi) int_0^pi f cos n t dt.
    """
    t = np.radians(np.asarray(theta_deg, dtype=np.float64))
    f = np.asarray(values, dtype=np.float64)
    t0, t1, f0, f1 = t[:-1], t[1:], f[:-1], f[1:]
    slope = (f1 - f0) / (t1 - t0)
    out = np.empty(n_modes + 1)
    out[0] = float(np.sum(0.5 * (f0 + f1) * (t1 - t0))) / math.pi
    for n in range(1, n_modes + 1):
        # int (f0 + m (t - t0)) cos(n t) dt, by parts
        s1, s0 = np.sin(n * t1), np.sin(n * t0)
        c1, c0 = np.cos(n * t1), np.cos(n * t0)
        part = (f1 * s1 - f0 * s0) / n + slope * (c1 - c0) / n**2
        out[n] = 2.0 / math.pi * float(np.sum(part))
    return out


def mean_cp(tables: HydroTables | None = None) -> float:
    """c_0: the ring mean of the measured Cp(theta) (``hydrodynamics.toml`` [cp]; -1 in
    potential flow) [-]. ``tables``: the measured data (None: the packaged file)."""
    t = tables if tables is not None else load_tables()
    return float(cosine_modes(t.theta_deg, t.cp, 1)[0])


def mean_dynamic_pressure(
    relative_flow_m_s: npt.ArrayLike, density_kg_m3: float, tables: HydroTables | None = None
) -> FloatArray:
    """The field's ring-mean term of the flow relative to the hull, (rho / 2) |W|^2 c_0 [Pa]:
    the mean of the measured Cp(theta) at the flow's whole dynamic pressure, which only an
    absolute (one-port) module reads (pipeline/sim/absolute.py, (A2)'s second term; both
    settings). ``relative_flow_m_s``: W, shape (..., d) [m/s] (its components summed in |W|^2)."""
    w = np.asarray(relative_flow_m_s, dtype=np.float64)
    a0 = 0.5 * density_kg_m3 * np.sum(w * w, axis=-1) * mean_cp(tables)
    return np.asarray(a0, dtype=np.float64)


def default_tables_path() -> Path:
    """The packaged ``pipeline/data/hydrodynamics.toml``."""
    return Path(str(resources.files("pipeline") / "data" / "hydrodynamics.toml"))


@cache
def load_tables(path: str | None = None) -> HydroTables:
    """Read the tables (cached); ``None``: the packaged data file."""
    p = Path(path) if path is not None else default_tables_path()
    d = tomllib.loads(p.read_text(encoding="utf-8"))

    def arr(table: str, key: str) -> FloatArray:
        return np.asarray(d[table][key], dtype=np.float64)

    return HydroTables(
        added_mass_coefficient=float(d["potential"]["added_mass_coefficient"]),
        theta_deg=arr("cp", "theta_deg"),
        cp=arr("cp", "cp"),
        n_modes=int(d["cp"]["n_modes"]),
        kc=arr("oscillatory", "kc"),
        cd=arr("oscillatory", "cd"),
        cm=arr("oscillatory", "cm"),
        cl=arr("oscillatory", "cl"),
        l_over_d=arr("end_effects", "length_over_diameter"),
        cd_finite=arr("end_effects", "cd_finite"),
        cd_2d=float(d["end_effects"]["cd_two_dimensional"]),
        lift_side=float(d["lift"]["side"]),
        ca_l_over_d=arr("added_mass_3d", "length_over_diameter"),
        ca_factor=arr("added_mass_3d", "factor"),
        kc_switch=float(d["low_kc"]["kc_switch"]),
        friction_attached=float(d["low_kc"]["friction_share_attached"]),
        friction_separated=float(d["low_kc"]["friction_share_separated"]),
    )


@cache
def data_section(name: str, path: str | None = None) -> dict[str, Any]:
    """One table of the hydrodynamics data file (``None``: the packaged file), as read."""
    p = Path(path) if path is not None else default_tables_path()
    section = tomllib.loads(p.read_text(encoding="utf-8"))[name]
    assert isinstance(section, dict)
    return dict(section)


def keulegan_carpenter(amplitude_m_s: float, frequency_hz: float, diameter_m: float) -> float:
    """KC = U_m T / D = U_m / (f D) [-] of a flow oscillating at ``frequency_hz``."""
    return float(amplitude_m_s / (frequency_hz * diameter_m))


@dataclass(frozen=True)
class HullFlow:
    """The hull-flow model of one hull (module docstring), for one disturbance.

    Attributes:
        kind: ``"measured"`` or ``"source"``.
        radius_m: hull radius R [m].
        length_m: hull length L [m] (for the end effect and the whole-hull masses).
        density_kg_m3: rho [kg/m^3].
        nu_m2_s: kinematic viscosity [m^2/s] (source: White's C_d(Re)).
        froude_krylov: f_k, 1 with the ambient pressure gradient, 0 without (source).
        added_mass_coefficient: C_a [-].
        cd: sectional C_d including the end effect [-]; ``None``: White's C_d(Re) (source).
        cl: twice-frequency lift coefficient including the end effect [-].
        lift_side: +1 (body +z) or -1.
        shape: drag-mode shape s_1..s_N (s_1 = 1) [-].
        attached: attached-flow share 1 - w of the quasi-steady field (module docstring) [-].
        friction: skin-friction share of the drag [-]: in the dynamics (the strip force) but
            not in the pressure field, whose drag modes carry (1 - friction) of it.
    """

    kind: str
    radius_m: float
    length_m: float
    density_kg_m3: float
    nu_m2_s: float
    froude_krylov: float
    added_mass_coefficient: float | FloatArray
    cd: float | FloatArray | None
    cl: float | FloatArray
    lift_side: float
    shape: tuple[float, ...]
    attached: float | FloatArray = 0.0
    friction: float | FloatArray = 0.0

    @classmethod
    def stack(cls, models: list[HullFlow]) -> HullFlow:
        """One model whose C_a, C_d, C_l are arrays of shape (n,): one entry per model.

        The models must share everything else (kind, hull, shape); used to vectorise a
        simulation over cells with different disturbances.
        """
        first = models[0]
        for m in models[1:]:
            if (m.kind, m.radius_m, m.length_m, m.shape) != (
                first.kind,
                first.radius_m,
                first.length_m,
                first.shape,
            ):
                raise ValueError("models differ in more than their coefficients")

        def col(name: str) -> FloatArray:
            return np.array([float(np.asarray(getattr(m, name))) for m in models])

        return cls(
            first.kind,
            first.radius_m,
            first.length_m,
            first.density_kg_m3,
            first.nu_m2_s,
            first.froude_krylov,
            col("added_mass_coefficient"),
            None if first.cd is None else col("cd"),
            col("cl"),
            first.lift_side,
            first.shape,
            col("attached"),
            col("friction"),
        )

    @classmethod
    def build(
        cls,
        kind: str,
        radius_m: float,
        length_m: float,
        density_kg_m3: float,
        kc: float | None = None,
        nu_m2_s: float = WATER_KINEMATIC_VISCOSITY_M2_S,
        added_mass_coefficient: float | None = None,
        tables: HydroTables | None = None,
    ) -> HullFlow:
        """The model of a hull for a disturbance of Keulegan-Carpenter number ``kc``.

        Args:
            kind: ``"measured"`` or ``"source"``.
            radius_m: R [m].
            length_m: L [m].
            density_kg_m3: rho [kg/m^3].
            kc: KC of the disturbance (None: steady or unknown: table C_d, potential C_a).
            nu_m2_s: kinematic viscosity [m^2/s].
            added_mass_coefficient: C_a override (None: C_m(KC) - 1, or the potential-flow
                value without a KC; the source's 0.1 for ``source``).
            tables: the measured data (None: the packaged file).
        """
        if kind == SOURCE:
            ca = (
                SOURCE_ADDED_MASS_COEFFICIENT
                if added_mass_coefficient is None
                else added_mass_coefficient
            )
            return cls(
                SOURCE, radius_m, length_m, density_kg_m3, nu_m2_s, 0.0, ca, None, 0.0, 1.0,
                (1.0, 1.0, SOURCE_WAKE_MODE),
            )  # fmt: skip
        if kind != MEASURED:
            raise ValueError(f"unknown hydrodynamics {kind!r} (expected one of {HYDRODYNAMICS})")
        t = tables if tables is not None else load_tables()
        modes = t.cp_modes
        shape = tuple(float(c / modes[1]) for c in modes[1:])
        end = t.end_factor(length_m / (2.0 * radius_m))
        ca_3d = t.added_mass_factor(length_m / (2.0 * radius_m))
        if kc is None:
            cd, ca, cl = t.cd_steady, t.added_mass_coefficient, 0.0
        else:
            _, cm_kc, cl_kc = (float(x) for x in t.oscillatory(kc))
            cd, ca, cl = t.drag_at(kc), cm_kc - 1.0, cl_kc
        ca = ca * ca_3d if added_mass_coefficient is None else added_mass_coefficient
        return cls(
            MEASURED, radius_m, length_m, density_kg_m3, nu_m2_s, 1.0, ca, cd * end, cl * end,
            t.lift_side, shape, t.attached_share(kc), t.friction_share(kc),
        )  # fmt: skip

    def take(self, index: npt.ArrayLike) -> HullFlow:
        """The entries ``index`` of a :meth:`stack`-ed model (scalars stay scalars)."""

        def pick(x: float | FloatArray | None) -> float | FloatArray | None:
            if x is None or np.ndim(x) == 0:
                return x
            return np.asarray(np.asarray(x)[np.asarray(index)], dtype=np.float64)

        ca, cl, att = pick(self.added_mass_coefficient), pick(self.cl), pick(self.attached)
        fr = pick(self.friction)
        assert ca is not None and cl is not None and att is not None and fr is not None
        return replace(
            self, added_mass_coefficient=ca, cd=pick(self.cd), cl=cl, attached=att, friction=fr
        )

    @property
    def n_modes(self) -> int:
        """Fourier modes of the field (a_1..a_N, b_1..b_N)."""
        return len(self.shape)

    @property
    def diameter_m(self) -> float:
        """D = 2 R [m]."""
        return 2.0 * self.radius_m

    def displaced_mass_kg(self, length_m: float | None = None) -> float:
        """rho pi R^2 l [kg] of a strip (whole hull by default)."""
        lm = self.length_m if length_m is None else length_m
        return self.density_kg_m3 * math.pi * self.radius_m**2 * lm

    def added_mass_kg(self, length_m: float | None = None) -> FloatArray:
        """m_a = C_a rho pi R^2 l [kg] of a strip (whole hull by default)."""
        return np.asarray(self.added_mass_coefficient * self.displaced_mass_kg(length_m))

    def flow_inertia_kg(self, length_m: float | None = None) -> FloatArray:
        """(f_k rho pi R^2 + m_a) per strip: what multiplies dU/dt on a held hull [kg]."""
        return self.froude_krylov * self.displaced_mass_kg(length_m) + self.added_mass_kg(length_m)

    def drag_coefficient(self, speed_m_s: npt.ArrayLike) -> FloatArray:
        """Sectional C_d at relative speed |v_rel| [-] (constant, or White's C_d(Re))."""
        s = np.asarray(speed_m_s, dtype=np.float64)
        if self.cd is None:
            return drag_coefficient(reynolds(s, self.diameter_m, self.nu_m2_s))
        return np.asarray(self.cd * np.ones(s.shape), dtype=np.float64)

    def coefficients(
        self,
        v_rel_yz: npt.ArrayLike,
        dv_rel_yz: npt.ArrayLike,
        du_yz: npt.ArrayLike,
        hessian_yz: npt.ArrayLike | None = None,
    ) -> FloatArray:
        """Fourier coefficients ``[a_1..a_N, b_1..b_N]`` [Pa] of the field, shape (..., 2N).

        Args:
            v_rel_yz: hull velocity relative to the fluid, ring-plane (y, z), (..., 2) [m/s].
            dv_rel_yz: its rate dv/dt - dU/dt, (..., 2) [m/s^2].
            du_yz: fluid acceleration dU/dt at the hull, (..., 2) [m/s^2].
            hessian_yz: second derivatives (H_yz, (H_zz - H_yy) / 2) of the ambient (wave)
                pressure at the hull axis in the ring-plane axes, (..., 2) [Pa/m^2] (None: a
                uniform flow). With the Froude-Krylov term on, the ambient pressure's quadratic
                part R^2/2 (n . H n) and the cylinder's mode-2 response (which doubles it on
                the surface) give a_2 += R^2 (H_zz - H_yy) / 2, b_2 += R^2 H_yz.
        """
        v = np.asarray(v_rel_yz, dtype=np.float64)
        dv = np.asarray(dv_rel_yz, dtype=np.float64)
        du = np.asarray(du_yz, dtype=np.float64)
        vy, vz = v[..., 0], v[..., 1]
        speed2 = vy * vy + vz * vz
        speed = np.sqrt(speed2)
        rho, r = self.density_kg_m3, self.radius_m
        # the pressure carries the form drag only: (1 - friction) of C_d
        k = (
            rho
            * (1.0 - np.asarray(self.friction))
            * self.drag_coefficient(speed)
            * speed2
            / math.pi
        )
        psi = np.arctan2(vy, vz)
        q = self.lift_side * rho * self.cl / math.pi
        n = self.n_modes
        out = np.empty((*speed.shape, 2 * n))
        for j, s in enumerate(self.shape, start=1):
            out[..., j - 1] = k * s * np.cos(j * psi)
            out[..., n + j - 1] = k * s * np.sin(j * psi)
        # attached (potential-flow) part of the quasi-steady field: (rho/2) W^2 2 cos 2 theta
        att = rho * speed2 * self.attached
        out[..., 1] += att * np.cos(2 * psi)
        out[..., n + 1] += att * np.sin(2 * psi)
        if hessian_yz is not None and n >= 2:
            h = np.asarray(hessian_yz, dtype=np.float64)
            out[..., 1] += self.froude_krylov * r * r * h[..., 1]
            out[..., n + 1] += self.froude_krylov * r * r * h[..., 0]
        fk, ca = self.froude_krylov, self.added_mass_coefficient
        out[..., 0] += -rho * r * (fk * du[..., 1] - ca * dv[..., 1]) - q * vy * vy
        out[..., n] += -rho * r * (fk * du[..., 0] - ca * dv[..., 0]) + q * vy * vz
        return out

    def velocity_force(self, v_rel_yz: npt.ArrayLike, length_m: float) -> FloatArray:
        """Drag plus lift (F_y, F_z) [N] of a strip, shape (..., 2): the velocity terms."""
        v = np.asarray(v_rel_yz, dtype=np.float64)
        vy, vz = v[..., 0], v[..., 1]
        speed = np.hypot(vy, vz)
        half = 0.5 * self.density_kg_m3 * self.diameter_m * length_m
        drag = -half * self.drag_coefficient(speed) * speed
        lift = half * self.lift_side * self.cl
        return np.stack([drag * vy - lift * vy * vz, drag * vz + lift * vy * vy], axis=-1)

    def friction_force(self, v_rel_yz: npt.ArrayLike, length_m: float) -> FloatArray:
        """Skin-friction part (F_y, F_z) [N] of a strip's drag, shape (..., 2): no port sees it."""
        v = np.asarray(v_rel_yz, dtype=np.float64)
        speed = np.hypot(v[..., 0], v[..., 1])
        half = 0.5 * self.density_kg_m3 * self.diameter_m * length_m
        drag = -half * np.asarray(self.friction) * self.drag_coefficient(speed) * speed
        return np.asarray(drag[..., None] * v, dtype=np.float64)

    def pressure_force(
        self,
        v_rel_yz: npt.ArrayLike,
        dv_rel_yz: npt.ArrayLike,
        du_yz: npt.ArrayLike,
        length_m: float,
    ) -> FloatArray:
        """(F_y, F_z) [N] of the strip's surface pressure: the strip force minus its friction.

        What the field's mode 1 integrates to (-pi R l (b_1, a_1)).
        """
        total = self.segment_force(v_rel_yz, dv_rel_yz, du_yz, length_m)
        return np.asarray(total - self.friction_force(v_rel_yz, length_m), dtype=np.float64)

    def segment_force(
        self,
        v_rel_yz: npt.ArrayLike,
        dv_rel_yz: npt.ArrayLike,
        du_yz: npt.ArrayLike,
        length_m: float,
    ) -> FloatArray:
        """(F_y, F_z) [N] on a strip: (f_k rho pi R^2 l) dU/dt - m_a dv_rel/dt + drag + lift."""
        dv = np.asarray(dv_rel_yz, dtype=np.float64)
        du = np.asarray(du_yz, dtype=np.float64)
        inertia = self.froude_krylov * self.displaced_mass_kg(length_m) * du
        inertia = inertia - np.asarray(self.added_mass_kg(length_m))[..., None] * dv
        return np.asarray(inertia + self.velocity_force(v_rel_yz, length_m), dtype=np.float64)
