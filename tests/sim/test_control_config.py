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
