"""pipeline.notices: which warnings are printed and which are only counted."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from pipeline.notices import MINOR_FRACTION, counts, fraction, is_minor, kind, to_print

POSE = "ring{r}: {a} of {b} pressure samples have no valid pose (outside the pose stream)"


@given(st.integers(0, 10_000), st.integers(1, 10_000))
def test_a_share_of_samples_is_minor_exactly_up_to_the_threshold(a: int, b: int) -> None:
    m = POSE.format(r=1, a=a, b=b)
    assert fraction(m) == a / b
    assert is_minor(m) == (a / b <= MINOR_FRACTION)


def test_absent_optional_topics_are_minor_and_rails_are_not() -> None:
    assert is_minor("optional topic /events (events) is absent")
    assert not is_minor("/lateral_line/ring1: module 3 at an ADC rail in 1 interval(s)")
    assert not is_minor("clock offset of this trial 72.7 +- 34.6 ms disagrees")
    assert fraction("no numbers here") is None


def test_kind_takes_out_numbers_names_and_the_log() -> None:
    a = kind("trial_pid_low_1.mcap: " + POSE.format(r=1, a=3, b=900))
    b = kind("trial_llff_high_2.mcap: " + POSE.format(r=1, a=70, b=1234))
    assert a == b and "#" in a and "mcap" not in a and "ring1" in a
    assert kind(POSE.format(r=2, a=3, b=900)) != a  # another ring: another kind
    assert kind("ring1 module 3: drift 2 Pa") == kind("ring1 module 5: drift 4.5 Pa")
    assert kind("trial 'a': x 1.5 s") == kind("trial 'bb': x 20 s")


def test_to_print_gives_one_line_per_kind_with_the_count() -> None:
    msgs = [
        "ring1 module 1: offset drift 3.1 Pa",
        "ring1 module 2: offset drift 4.0 Pa",
        "ring2 module 5: offset drift 2.2 Pa",
        POSE.format(r=1, a=1, b=1000),  # minor: not printed
        "ring1: module 3 at an ADC rail in 1 interval(s)",
    ]
    assert to_print(msgs) == [
        "ring1 module 1: offset drift 3.1 Pa (and 1 more like it)",
        "ring2 module 5: offset drift 2.2 Pa",
        "ring1: module 3 at an ADC rail in 1 interval(s)",
    ]
    assert counts(msgs) == {kind(msgs[3]): 1}
    assert to_print([POSE.format(r=1, a=50, b=1000)]) == [POSE.format(r=1, a=50, b=1000)]
