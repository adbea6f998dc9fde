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
