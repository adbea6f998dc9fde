"""The control study's configuration: every key explained, every error naming file and key,
and the hull and rings checked by the same code as a campaign's."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from click.testing import CliRunner

from pipeline.cli import main
from pipeline.errors import ConfigError
from pipeline.sim.control_config import default_config_path, load_config


def test_every_config_key_has_a_reason() -> None:
    lines = default_config_path().read_text().splitlines()
    for i, line in enumerate(lines):
        if re.match(r"^\s*[a-z_]+\s*=", line):
            assert lines[i - 1].lstrip().startswith("#"), f"no reason above: {line}"


def test_bad_config_names_the_key(tmp_path: Path) -> None:
    text = default_config_path().read_text().replace("rate_hz = 50.0", "rate_hz_typo = 50.0")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"bad.toml: control.rate_hz_typo: unknown key"):
        load_config(path)
    result = CliRunner().invoke(
        main, ["control-sim", "--config", str(path), "--reports", str(tmp_path / "out")]
    )
    assert result.exit_code == 2
    assert "rate_hz_typo" in result.output and "Traceback" not in result.output


def test_quick_config_is_shorter_with_fewer_seeds() -> None:
    cfg = load_config()
    q = cfg.quick()
    assert q.duration_s < cfg.duration_s and len(q.seeds) == cfg.quick_seeds < len(cfg.seeds)


def _with_first_ring_angles(tmp_path: Path, angles: str) -> Path:
    text, n = re.subn(
        r"module_angles_rad = \[[^]]*\]",
        f"module_angles_rad = {angles}",
        default_config_path().read_text(),
        count=1,
    )
    assert n == 1
    path = tmp_path / "rings.toml"
    path.write_text(text)
    return path


def test_a_repeated_module_angle_is_refused_as_in_a_campaign(tmp_path: Path) -> None:
    path = _with_first_ring_angles(tmp_path, f"[0.5, 1.5, 2.5, 3.5, 4.5, {0.5 + 2 * math.pi!r}]")
    with pytest.raises(
        ConfigError,
        match=r"rings.toml: lateral_line.rings\[0\].module_angles_rad: module 6 repeats",
    ):
        load_config(path)


def test_ring_and_hull_checks_are_the_campaign_ones(tmp_path: Path) -> None:
    text = default_config_path().read_text()
    bad = tmp_path / "alpha.toml"
    bad.write_text(re.sub(r"port_separation_rad = [0-9.e-]+", "port_separation_rad = 3.5", text))
    with pytest.raises(ConfigError, match=r"lateral_line.rings\[0\].port_separation_rad"):
        load_config(bad)
    cfg = load_config()
    h = cfg.hull
    assert h.mass_kg == pytest.approx(
        h.density_kg_m3 * math.pi * h.radius_m**2 * h.length_m, rel=1e-12
    )


def test_a_bad_sensing_mode_names_the_key(tmp_path: Path) -> None:
    text = default_config_path().read_text().replace('mode = "estimator"', 'mode = "perfect"')
    path = tmp_path / "sensing.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"sensing.toml: sensing.mode: expected one of ideal"):
        load_config(path)
    neg = tmp_path / "neg.toml"
    neg.write_text(
        default_config_path().read_text().replace("slope_rel_se = 0.", "slope_rel_se = -0.")
    )
    with pytest.raises(ConfigError, match=r"neg.toml: sensing.slope_rel_se: must be non-negative"):
        load_config(neg)


def test_without_a_sensing_table_the_study_senses_ideally(tmp_path: Path) -> None:
    text = default_config_path().read_text()
    path = tmp_path / "old.toml"
    path.write_text(text[: text.index("[sensing]")])
    assert load_config(path).sensing.mode == "ideal"


def test_a_tapered_hull_sways_as_the_cylinder_of_its_volume(tmp_path: Path) -> None:
    """Rings of their own radius (docs/manifest.md): m = rho sum pi R_i^2 l_i and the hull's
    radius R_eq = sqrt(V / (pi L)), as SwayHull.from_vehicle gives a campaign's tapered hull;
    each ring keeps its radius for its readings and force."""
    text = default_config_path().read_text()
    text = text.replace(
        'name = "ring2"\n', 'name = "ring2"\n# the tapered stern\nradius_m = 0.07\n', 1
    )
    path = tmp_path / "tapered.toml"
    path.write_text(text)
    cfg = load_config(path)
    v = 0.56 * math.pi * (0.1**2 + 0.07**2)
    assert cfg.hull.mass_kg == pytest.approx(998.0 * v, rel=1e-12)
    assert cfg.hull.radius_m == pytest.approx(math.sqrt(v / (math.pi * 1.12)), rel=1e-12)
    assert [r.radius_m for r in cfg.rings] == [0.1, 0.07]


def test_an_absolute_ring_is_refused_with_the_key(tmp_path: Path) -> None:
    text = default_config_path().read_text()
    path = tmp_path / "absolute.toml"
    path.write_text(text.replace('name = "ring2"\n', 'name = "ring2"\n# one port\nports = 1\n', 1))
    with pytest.raises(ConfigError, match=r"absolute.toml: lateral_line.rings\[1\].ports"):
        load_config(path)
