"""Names that reach output paths (pipeline/names.py, docs/manifest.md "Names"): every hostile
name of every kind is refused when the manifest is loaded, with the file, the key, the name and
the rule; every accepted name stays one plain path component."""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline import names
from pipeline.config import load_campaign
from pipeline.errors import ConfigError
from pipeline.layout import INGEST_TABLES

RING = """
[[vehicle.rings]]
name = {name}
segment_length_m = 0.56
port_separation_rad = 1.0
module_angles_rad = [0.5, 1.5, 2.5, 3.5, 4.5, 5.5]
"""


def toml_string(s: str) -> str:
    """``s`` as a TOML basic string, every character outside printable ASCII escaped."""
    ok = [c if " " <= c <= "~" and c not in '"\\' else f"\\U{ord(c):08X}" for c in s]
    return '"' + "".join(ok) + '"'


def manifest(
    campaign: str = "test-campaign",
    rings: Sequence[str] = ("ring1", "ring2"),
    cals: Sequence[str] = ("cal-1", "cal-2"),
    trials: Sequence[str] = ("pid-low-1", "llff-low-1"),
    logs: Sequence[str] = ("t1.mcap", "t2.mcap"),
) -> str:
    """A manifest with these names; trial i reads ``logs[i]`` with calibration ``cals[0]``."""
    q = toml_string
    text = f"name = {q(campaign)}\n\n[vehicle]\nradius_m = 0.1\nlength_m = 1.12\n"
    text += "".join(RING.format(name=q(r)) for r in rings)
    for i, c in enumerate(cals):
        text += f"\n[[calibration]]\nname = {q(c)}\nlog = {q(f'cal{i}.mcap')}\n"
    for t, log in zip(trials, logs, strict=True):
        text += f"\n[[trial]]\nname = {q(t)}\nlog = {q(log)}\ncalibration = {q(cals[0])}\n"
    return text


def load_text(text: str) -> None:
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "campaign.toml"
        path.write_text(text, encoding="utf-8")
        load_campaign(path, check_logs=False)


#: kind -> (manifest with ``name`` at the second entry of that kind, the key it is reported at)
KINDS: dict[str, tuple[Callable[[str], str], str]] = {
    "campaign": (lambda n: manifest(campaign=n), "name"),
    "ring": (lambda n: manifest(rings=("ring1", n)), "vehicle.rings[1].name"),
    "calibration": (lambda n: manifest(cals=("cal-1", n)), "calibration[1].name"),
    "trial": (lambda n: manifest(trials=("pid-low-1", n)), "trial[1].name"),
    "log": (lambda n: manifest(logs=("t1.mcap", f"{n}.mcap")), "trial[1].log"),
}

SAFE_CHARS = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-."
safe_names = st.from_regex(names.SAFE, fullmatch=True).filter(
    lambda s: ".." not in s and len(s) <= names.MAX_LENGTH
)
word = st.text(alphabet=SAFE_CHARS[:-1], min_size=1, max_size=12)
no_surrogates = st.characters(codec="utf-8")

#: unicode look-alikes of the safe characters and of the separators
LOOKALIKES = "\u2215\u2044\u29f8\uff0f\uff3c\u2024\uff0e\u0430\u0435\u0456\u03bf\u00a0\u200b"

hostile = st.one_of(
    # traversal: '..' as a step, at either end or alone
    st.lists(st.sampled_from(["..", ".", "x", "etc", "passwd"]), min_size=1, max_size=6)
    .map("/".join)
    .filter(lambda s: ".." in s or "/" in s or s == "."),
    st.builds(lambda a, b: f"{a}..{b}", word | st.just(""), word | st.just("")),
    # separators inside a name
    st.builds(lambda a, s, b: f"{a}{s}{b}", word, st.sampled_from(["/", "\\", ":"]), word),
    # absolute paths
    st.builds(lambda a: f"/{a}", word),
    st.builds(lambda a: f"C:\\{a}", word),
    st.builds(lambda a: f"~/{a}", word),
    # empty, '.', leading '.' or '-'
    st.sampled_from(["", ".", "..", "...", ".hidden", "-h", "--output"]),
    st.builds(lambda a: f".{a}", word),
    st.builds(lambda a: f"-{a}", word),
    # unicode look-alikes and other non-ASCII or control characters inside a safe name
    st.builds(lambda a, c, b: f"{a}{c}{b}", word, st.sampled_from(LOOKALIKES), word),
    st.builds(
        lambda a, c: f"{a}{c}",
        word,
        no_surrogates.filter(lambda c: c not in SAFE_CHARS),
    ),
    # too long
    st.integers(names.MAX_LENGTH + 1, 300).map(lambda n: "x" * n),
)


@pytest.mark.parametrize("kind", list(KINDS))
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=hostile)
def test_every_hostile_name_of_every_kind_is_refused_at_load(kind: str, name: str) -> None:
    build, key = KINDS[kind]
    if kind == "log":
        # a log may sit in a subfolder of RAW (its path is checked against RAW separately):
        # only its file name must be safe, so the separators become backslashes here
        name = name.replace("/", "\\")
    with pytest.raises(ConfigError) as err:
        load_text(build(name))
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(f"campaign.toml: {key}: "), msg
    if name == "" and kind != "log":  # the string check comes first
        assert "expected a non-empty string, got ''" in msg
        return
    assert names.RULE in msg, msg
    assert f" {name!r} " in msg, msg


@pytest.mark.parametrize("kind", list(KINDS))
@settings(max_examples=30, deadline=None)
@given(name=safe_names.filter(lambda s: s.lower() != s.upper()))
def test_names_equal_after_case_folding_are_refused(kind: str, name: str) -> None:
    if kind == "campaign":
        return  # one campaign name: nothing to collide with
    other = name.swapcase()
    builds: dict[str, Callable[[], str]] = {
        "ring": lambda: manifest(rings=(name, other)),
        "calibration": lambda: manifest(cals=(name, other)),
        "trial": lambda: manifest(trials=(name, other)),
        "log": lambda: manifest(logs=(f"{name}.mcap", f"{other}.mcap")),
    }
    build = builds[kind]
    if kind == "ring" and name.casefold() in {t.casefold() for t in INGEST_TABLES}:
        return
    with pytest.raises(ConfigError, match="after case folding") as err:
        load_text(build())
    second = {"ring": "vehicle.rings[1].name", "log": "trial[1].log"}.get(kind, f"{kind}[1].name")
    assert str(err.value).startswith(f"campaign.toml: {second}: "), err.value
    assert repr(other) in str(err.value) and repr(name) in str(err.value)


@pytest.mark.parametrize("table", [*INGEST_TABLES, "POSE", "Aligned"])
def test_a_ring_cannot_take_the_name_of_an_ingest_table(table: str) -> None:
    with pytest.raises(ConfigError, match=r"vehicle.rings\[1\].name: ring name .* is taken"):
        load_text(manifest(rings=("ring1", table)))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=safe_names)
def test_an_accepted_name_is_one_plain_path_component(name: str) -> None:
    """Independent of the rule's construction: a safe name, put under any folder, names a
    child of that folder and nothing else, on every file system."""
    assert names.problem(name) is None
    assert name.isascii() and name.isprintable()
    assert Path(name).name == name and not Path(name).is_absolute()
    assert name not in (".", "..") and not name.startswith(("-", "."))
    root = Path("/srv/out")
    assert (root / name).resolve().parent == root
    assert (root / f"{name}.parquet").resolve().parent == root
    assert (root / "x" / f"{name}.json").resolve().parent == root / "x"


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    rings=st.lists(safe_names, min_size=1, max_size=3, unique_by=str.casefold),
    cals=st.lists(safe_names, min_size=1, max_size=3, unique_by=str.casefold),
    trials=st.lists(safe_names, min_size=2, max_size=2, unique_by=str.casefold),
)
def test_manifests_of_safe_names_load(rings: list[str], cals: list[str], trials: list[str]) -> None:
    reserved = {t.casefold() for t in INGEST_TABLES}
    rings = [r for r in rings if r.casefold() not in reserved] or ["ring1"]
    load_text(manifest(rings=rings, cals=cals, trials=trials))


def test_problem_names_each_reason() -> None:
    assert names.problem("") == "is empty"
    assert names.problem("a..b") == "contains '..'"
    assert names.problem("a/b") == "contains '/'"
    assert names.problem(".a") == "starts with '.'"
    assert names.problem("-a") == "starts with '-'"
    assert names.problem("a\u2215b") == "contains '\u2215'"
    assert names.problem("x" * 65) == "is 65 characters long"
    assert names.problem("x" * 64) is None and names.problem("_a.b-c") is None


def test_the_example_campaigns_names_all_pass() -> None:
    from pipeline.sim.campaign import manifest_text
    from pipeline.sim.spec import default_campaign

    for spec in (
        default_campaign(0.1),
        default_campaign(0.1, clean=True),
        default_campaign(0.1, clean=True, sensors="absolute"),
    ):
        load_text(manifest_text(spec))
        load_text(manifest_text(spec, ring_format="float32-pa"))


def test_the_example_campaign_states_its_waves_axial_ratio() -> None:
    """The oblique wave's axial flow (-tan 35 deg per unit sway, docs/synth.md) is in the
    manifest the flow stage reads; the source setting's wave has none, and writes no key."""
    import math

    from pipeline.sim.campaign import manifest_text
    from pipeline.sim.spec import default_campaign

    spec = default_campaign(0.1, clean=True)
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "campaign.toml"
        path.write_text(manifest_text(spec), encoding="utf-8")
        ratio = load_campaign(path, check_logs=False).processing.flow_axial_ratio
    assert ratio == spec.tank.axial_ratio
    assert abs(ratio + math.tan(math.radians(35.0))) < 1e-12
