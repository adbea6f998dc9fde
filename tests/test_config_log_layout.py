"""A log with its own layout (``[trial.topics]``, ``[calibration.topics]``): what it replaces,
what it inherits, and each mistake's own message (docs/manifest.md "A log with its own
layout")."""

from pathlib import Path

import pytest
from test_config import GOOD, write

from pipeline.config import PoseFields, RingFields, load_campaign
from pipeline.errors import ConfigError

#: the trial's log, written by an older driver: another pose topic and mapping, ring1 in Pa
#: as a Float32MultiArray, ring2 as one FluidPressure topic per module
OWN = """
[trial.topics]
pose = "/odom"
rings = { ring1 = "/old/ring1" }

[trial.topics.fields.rings.ring1]
values = "data"
stamp = "log"
unit = "Pa"

[trial.topics.fields.rings.ring2]
module_topics = ["/m/1", "/m/2", "/m/3", "/m/4", "/m/5"]
values = "fluid_pressure"
unit = "Pa"

[trial.topics.fields.pose]
position = "pose.pose.position"
orientation = "pose.pose.orientation"
"""

#: the campaign's default: both rings in Pa (the unit a log's layout may not change)
PA = """
[topics.fields.rings.ring1]
unit = "Pa"

[topics.fields.rings.ring2]
unit = "Pa"
"""


def _campaign_text(own: str = OWN) -> str:
    head, trials = GOOD.split("[[calibration]]")
    return head + PA + "\n[[calibration]]" + trials + own


def test_a_log_layout_replaces_what_it_names_and_inherits_the_rest(tmp_path: Path) -> None:
    c = load_campaign(write(tmp_path, _campaign_text()))
    (trial,) = c.trials
    assert c.calibrations[0].layout is None and trial.layout is not None
    assert c.for_log(c.calibrations[0].log) is c  # no layout of its own: the campaign's
    t = c.for_log(tmp_path / "logs" / ".." / "logs" / "t1.mcap")  # any spelling of the path
    assert t.topics.pose == "/odom" and t.topics.plate == c.topics.plate
    assert t.topics.pose_fields == PoseFields("pose.pose.position", "pose.pose.orientation")
    r1, r2 = t.vehicle.rings
    assert r1.topic == "/old/ring1" and r1.fields == RingFields("data", None, "log", "Pa")
    assert r2.fields.module_topics == ("/m/1", "/m/2", "/m/3", "/m/4", "/m/5")
    assert r2.fields.unit == "Pa"  # inherited where not given
    # geometry, clock and everything but the layout stay the campaign's
    assert t.vehicle.rings[1].module_angles_rad == c.vehicle.rings[1].module_angles_rad
    assert t.vehicle.radius_m == c.vehicle.radius_m and t.trials == c.trials
    # the campaign itself is unchanged
    assert c.topics.pose == "/vicon/auv" and c.vehicle.rings[1].topic == "/ll/aft"


def test_a_ring_topic_alone_keeps_the_campaign_mapping(tmp_path: Path) -> None:
    own = '\n[trial.topics]\nrings = { ring2 = "/new/aft" }\n'
    c = load_campaign(write(tmp_path, _campaign_text(own)))
    r1, r2 = c.for_log(c.trials[0].log).vehicle.rings
    assert r2.topic == "/new/aft" and r2.fields == c.vehicle.rings[1].fields
    assert r1 == c.vehicle.rings[0]


def test_a_calibration_may_have_its_own_layout(tmp_path: Path) -> None:
    text = _campaign_text("").replace(
        'log = "cal.mcap"\n', 'log = "cal.mcap"\ntopics = { pose = "/qualisys/auv" }\n'
    )
    c = load_campaign(write(tmp_path, text))
    assert c.for_log(c.calibrations[0].log).topics.pose == "/qualisys/auv"
    assert c.for_log(c.trials[0].log).topics.pose == "/vicon/auv"


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            'pose = "/odom"',
            'poses = "/odom"',
            "trial[0].topics.poses: unknown key; did you mean 'pose'?",
        ),
        (
            'rings = { ring1 = "/old/ring1" }',
            'rings = { ring3 = "/old/ring1" }',
            "trial[0].topics.rings.ring3: no ring of that name",
        ),
        (
            'rings = { ring1 = "/old/ring1" }',
            "rings = { ring1 = 3 }",
            "trial[0].topics.rings: expected a table of ring name = topic string",
        ),
        (
            "[trial.topics.fields.rings.ring1]",
            "[trial.topics.fields.rings.ring9]",
            "trial[0].topics.fields.rings.ring9: no ring of that name",
        ),
        (
            'stamp = "log"\nunit = "Pa"',
            'stamp = "log"\nunit = "hPa"',
            "trial[0].topics.fields.rings.ring1.unit: 'hPa' differs from the campaign's 'Pa' "
            "for this ring (its calibration's gains are in that unit)",
        ),
        (
            'stamp = "log"\nunit = "Pa"',
            'stamp = "log"\nunit = "psi"',
            "trial[0].topics.fields.rings.ring1.unit: must be one of counts, Pa, hPa, mbar, kPa",
        ),
        (
            '"/m/4", "/m/5"]',
            '"/m/4"]',
            "trial[0].topics.fields.rings.ring2.module_topics: 4 topics, the ring has 5 modules",
        ),
        (
            '"/m/4", "/m/5"]',
            '"/m/4", "/odom"]',
            "trial[0].topics.fields.rings.ring2.module_topics: '/odom' is already the topic of "
            "trial[0].topics.pose",
        ),
        (
            'rings = { ring1 = "/old/ring1" }',
            'rings = { ring1 = "/old/ring1", ring2 = "/old/ring2" }',
            "trial[0].topics.fields.rings.ring2.module_topics: the ring also has a topic in "
            "trial[0].topics.rings.ring2 (give one)",
        ),
        (
            'orientation = "pose.pose.orientation"',
            'orientation = "pose..orientation"',
            "trial[0].topics.fields.pose.orientation:",
        ),
    ],
)
def test_each_log_layout_mistake_has_its_own_message(
    tmp_path: Path, old: str, new: str, message: str
) -> None:
    text = _campaign_text()
    assert old in text
    with pytest.raises(ConfigError) as err:
        load_campaign(write(tmp_path, text.replace(old, new, 1)))
    assert str(err.value).startswith("campaign.toml: " + message)
    assert "\n" not in str(err.value)


def test_a_log_layout_must_be_a_table(tmp_path: Path) -> None:
    text = _campaign_text("").replace('controller = "pid"', 'controller = "pid"\ntopics = "/odom"')
    with pytest.raises(ConfigError, match=r"^campaign.toml: trial\[0\].topics: expected a table$"):
        load_campaign(write(tmp_path, text))
    text = _campaign_text("\n[trial.topics]\nfields = 2\n")
    with pytest.raises(ConfigError, match=r"^campaign.toml: trial\[0\].topics.fields: expected a"):
        load_campaign(write(tmp_path, text))


def test_a_ring_topic_needs_a_mapping_where_the_campaign_reads_modules(tmp_path: Path) -> None:
    head, trials = GOOD.replace('rings = { ring2 = "/ll/aft" }\n', "").split("[[calibration]]")
    per_module = (
        '\n[topics.fields.rings.ring2]\nmodule_topics = ["/a", "/b", "/c", "/d", "/e"]\n'
        'values = "fluid_pressure"\nunit = "Pa"\n'
    )
    text = head + per_module + "\n[[calibration]]" + trials
    text += '\n[trial.topics]\nrings = { ring2 = "/all/aft" }\n'
    with pytest.raises(ConfigError) as err:
        load_campaign(write(tmp_path, text))
    assert str(err.value) == (
        "campaign.toml: trial[0].topics.rings.ring2: the campaign reads this ring from one topic "
        "per module; give this log's mapping in trial[0].topics.fields.rings.ring2 as well"
    )
    # with the mapping, the ring comes from one topic with the default name unless given
    text += '\n[trial.topics.fields.rings.ring2]\nvalues = "data"\n'
    c = load_campaign(write(tmp_path, text))
    r2 = c.for_log(c.trials[0].log).vehicle.rings[1]
    assert r2.topic == "/all/aft" and r2.fields.unit == "Pa" and not r2.fields.module_topics


def test_two_entries_on_one_log_need_one_layout(tmp_path: Path) -> None:
    text = _campaign_text().replace('log = "cal.mcap"', 'log = "logs/t1.mcap"')
    with pytest.raises(ConfigError) as err:
        load_campaign(write(tmp_path, text))
    assert str(err.value) == (
        "campaign.toml: trial 'pid-low-1': reads the log of calibration 'cal-1' with another "
        "layout (a log is ingested once: give both entries the same topics table)"
    )
