"""Security rules (issue 10): nothing read from input is unpickled or evaluated."""

import re
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "pipeline"

FORBIDDEN = [
    (re.compile(r"^\s*import pickle|^\s*from pickle|\bpickle\.load"), "pickle"),
    (re.compile(r"(?<![\w.])eval\("), "eval"),
    (re.compile(r"(?<![\w.])exec\("), "exec"),
    (re.compile(r"allow_pickle\s*=\s*True"), "numpy allow_pickle"),
    (re.compile(r"yaml\.load\("), "yaml.load"),
    (re.compile(r"shell\s*=\s*True"), "subprocess shell=True"),
]


def test_no_unsafe_deserialisation_or_evaluation() -> None:
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for n, line in enumerate(path.read_text().splitlines(), 1):
            for pattern, what in FORBIDDEN:
                if pattern.search(line):
                    offenders.append(f"{path.relative_to(PACKAGE.parent)}:{n}: {what}")
    assert not offenders, offenders


def test_the_rule_catches_an_offender(tmp_path: Path) -> None:
    sample = "data = pickle.load(f)\nx = eval(text)\n"
    hits = [what for line in sample.splitlines() for p, what in FORBIDDEN if p.search(line)]
    assert hits == ["pickle", "eval"]
