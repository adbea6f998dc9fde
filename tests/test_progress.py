"""Progress bars: drawn on a terminal, silent in logs."""

import pytest

from pipeline import progress as prog


def test_silent_when_not_a_terminal(capsys: pytest.CaptureFixture[str]) -> None:
    assert list(prog.progress(range(5), label="work", length=5)) == [0, 1, 2, 3, 4]
    captured = capsys.readouterr()
    assert captured.err == "" and captured.out == ""


def test_bar_on_a_terminal(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(prog, "interactive", lambda: True)
    assert list(prog.progress(range(3), label="work", length=3)) == [0, 1, 2]
    assert "work" in capsys.readouterr().err
