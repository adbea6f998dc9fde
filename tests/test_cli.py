"""Every registered command answers --help; the group reports bad input in one line."""

from pathlib import Path

import click
from click.testing import CliRunner

from pipeline.cli import main


def test_group_help() -> None:
    result = CliRunner().invoke(main, ["--help"])
    assert result.exit_code == 0
    assert "Lateral-line pipeline" in result.output


def test_every_command_has_help() -> None:
    runner = CliRunner()
    names = main.list_commands(None)  # type: ignore[arg-type]
    for name in names:
        result = runner.invoke(main, [name, "--help"])
        assert result.exit_code == 0, (name, result.output)
        assert len(result.output.splitlines()) > 3, name


def test_help_lists_every_command_without_importing_the_heavy_libraries() -> None:
    import subprocess
    import sys

    from pipeline.cli import COMMANDS, SUMMARIES

    assert set(SUMMARIES) == set(COMMANDS)
    assert all(0 < len(line) <= 72 for line in SUMMARIES.values())
    code = (
        "import sys\n"
        "from pipeline.cli import main\n"
        "try:\n"
        "    main(['--help'])\n"
        "except SystemExit:\n"
        "    pass\n"
        "heavy = [m for m in ('scipy', 'matplotlib', 'pandas', 'pyarrow') if m in sys.modules]\n"
        "print('HEAVY', heavy)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert "HEAVY []" in out
    for name in COMMANDS:
        assert name in out


def _options() -> list[tuple[str, click.Option]]:
    """Every option of every registered command, with the command's name."""
    from pipeline.cli import COMMANDS

    found = []
    for name in COMMANDS:
        command = main.get_command(click.Context(main), name)
        assert command is not None, name
        found += [(name, p) for p in command.params if isinstance(p, click.Option)]
    return found


def test_no_path_option_defaults_relative_to_the_working_directory() -> None:
    relative = [
        (name, p.name)
        for name, p in _options()
        if isinstance(p.type, click.Path)
        and isinstance(p.default, (str, Path))
        and not Path(p.default).is_absolute()
    ]
    assert not relative, relative


def test_shared_options_mean_the_same_everywhere() -> None:
    """docs/cli.md: --campaign takes the manifest or its raw folder, --processed and --reports
    are folders, and the old --output-dir / --forces-dir spellings are gone."""
    options = _options()
    campaign = [(name, p) for name, p in options if "--campaign" in p.opts]
    assert len(campaign) >= 10
    for name, p in campaign:
        assert isinstance(p.type, click.Path) and p.type.file_okay and p.type.dir_okay, name
    for name, p in options:
        if {"--reports", "--processed"} & set(p.opts):
            assert isinstance(p.type, click.Path) and not p.type.file_okay, (name, p.opts)
    assert not [n for n, p in options if {"--output-dir", "--forces-dir"} & set(p.opts)]


# --- names (issue 30): a hostile manifest stops every stage ---------------------------------


def _hostile(tmp_path: Path) -> Path:
    """A raw folder whose manifest names its second trial ``../../../x``."""
    from test_config_names import manifest

    raw = tmp_path / "raw"
    raw.mkdir()
    (raw / "campaign.toml").write_text(manifest(trials=("pid-low-1", "../../../x")))
    for log in ("cal0.mcap", "cal1.mcap", "t1.mcap", "t2.mcap"):
        (raw / log).write_bytes(b"")
    return raw


def test_a_hostile_manifest_stops_every_stage_in_one_line_writing_nothing(tmp_path: Path) -> None:
    raw = _hostile(tmp_path)
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "x.parquet").write_bytes(b"")
    p, r, given = tmp_path / "p", tmp_path / "r", str(tmp_path / "in")
    camp = ["--campaign", str(raw / "campaign.toml")]
    folders = ["--processed", str(p), "--reports", str(r)]
    commands = [
        ["ingest", str(raw / "t1.mcap"), *camp, "--output", str(p / "ingest" / "t1")],
        ["calibrate", given, *camp, "--name", "cal-1", "--output", str(p / "c.json")],
        ["dynamic", given, *camp, "--calibration", f"{given}/x.parquet", "--output", str(p / "d")],
        ["forces", f"{given}/x.parquet", *camp, "--output", str(p / "f.parquet")],
        ["robustness", f"{given}/x.parquet", *camp, "--reports", str(r)],
        ["pressure-figure", f"{given}/x.parquet", *camp, "--reports", str(r)],
        ["buoyancy", *camp, *folders],
        ["trials", *camp, *folders],
        ["trial-figures", *camp, *folders],
        ["report", *camp, *folders],
    ]
    before = sorted(tmp_path.rglob("*"))
    for args in commands:
        res = CliRunner().invoke(main, args)
        assert res.exit_code == 2, (args[0], res.output)
        assert res.output.count("\n") == 1 and "Traceback" not in res.output, res.output
        want = "llpipe: error: campaign.toml: trial[1].name: name '../../../x' contains '..'"
        if args[0] != "pressure-figure":  # it reads its (here empty) table before the manifest
            assert res.output.startswith(want), (args[0], res.output)
        assert sorted(tmp_path.rglob("*")) == before, args[0]
