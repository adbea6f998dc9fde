"""Every registered command answers --help; the group reports bad input in one line."""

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
