"""The figures' colours stay apart for colour-blind readers (pipeline/report/style.py).

Dichromacy is simulated with the matrices of Machado, Oliveira & Fernandes (2009, severity 1;
pipeline/data/colour_vision.toml); distances are CIEDE2000 (Sharma, Wu & Dalal 2005), checked
here against the published test pairs of that paper.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from pipeline.report.colour_vision import (
    delta_e_2000,
    hex_to_rgb,
    lab_to_srgb,
    min_difference,
    rgb_to_hex,
    simulate,
    srgb_to_lab,
)
from pipeline.report.style import CATEGORY_COLOURS, CONTROLLER_COLOURS, azimuth_lab, module_colour
from pipeline.sim.spec import default_vehicle

#: Smallest CIEDE2000 between two modules of one ring, for red-green dichromats.
MIN_MODULE_DE = 12.0
#: Smallest CIEDE2000 between two category (Okabe-Ito) colours, for red-green dichromats.
MIN_CATEGORY_DE = 10.0
RED_GREEN = ("protanopia", "deuteranopia")


@pytest.mark.parametrize(
    ("lab1", "lab2", "de"),
    [  # Sharma et al. 2005, Table 1, pairs 1, 2, 7, 13 and 25
        ((50.0, 2.6772, -79.7751), (50.0, 0.0, -82.7485), 2.0425),
        ((50.0, 3.1571, -77.2803), (50.0, 0.0, -82.7485), 2.8615),
        ((50.0, 0.0, 0.0), (50.0, -1.0, 2.0), 2.3669),
        ((50.0, 2.5, 0.0), (50.0, 3.2592, 0.3350), 1.0000),
        ((60.2574, -34.0099, 36.2677), (60.4626, -34.1751, 39.4387), 1.2644),
    ],
)
def test_ciede2000_against_the_published_pairs(
    lab1: tuple[float, ...], lab2: tuple[float, ...], de: float
) -> None:
    assert delta_e_2000(np.array(lab1), np.array(lab2)) == pytest.approx(de, abs=1e-4)
    assert delta_e_2000(np.array(lab2), np.array(lab1)) == pytest.approx(de, abs=1e-4)


def test_lab_of_the_srgb_primaries() -> None:
    """CIE L*a*b* of white, black and sRGB red (independent published values)."""
    np.testing.assert_allclose(srgb_to_lab(np.ones(3)), [100.0, 0.0, 0.0], atol=0.01)
    np.testing.assert_allclose(srgb_to_lab(np.zeros(3)), [0.0, 0.0, 0.0], atol=0.01)
    np.testing.assert_allclose(srgb_to_lab(np.array([1.0, 0, 0])), [53.24, 80.09, 67.20], atol=0.05)


@given(st.tuples(*[st.integers(0, 255)] * 3))
def test_lab_round_trip(rgb: tuple[int, int, int]) -> None:
    c = "#" + "".join(f"{x:02x}" for x in rgb)
    assert rgb_to_hex(lab_to_srgb(srgb_to_lab(hex_to_rgb(c)))) == c


def test_dichromats_see_red_and_green_alike() -> None:
    """The simulation does what it is for: pure red and a green of its lightness collapse,
    while blue and yellow stay apart, and grey stays grey (each row of a Machado matrix sums
    to 1)."""
    red, green = "#d62728", "#2ca02c"
    for kind in RED_GREEN:
        assert min_difference([red, green], kind) < 0.35 * min_difference([red, green])
        assert min_difference(["#0072b2", "#f0e442"], kind) > 40
        np.testing.assert_allclose(simulate(np.full(3, 0.5), kind), 0.5, atol=2e-3)


@pytest.mark.parametrize("n", [4, 5, 6, 8])
@pytest.mark.parametrize("offset", [0.0, 0.5])
def test_modules_of_an_even_ring_stay_apart(n: int, offset: float) -> None:
    colours = [module_colour(2 * math.pi * (k + offset) / n) for k in range(n)]
    for kind in RED_GREEN:
        assert min_difference(colours, kind) >= MIN_MODULE_DE, kind
    assert min_difference(colours) >= MIN_MODULE_DE


def test_modules_of_the_example_vehicle_stay_apart() -> None:
    for ring in default_vehicle().rings:
        colours = [module_colour(g) for g in ring.module_angles_rad]
        for kind in RED_GREEN:
            assert min_difference(colours, kind) >= MIN_MODULE_DE, (ring.name, kind)


def test_the_old_palette_would_fail() -> None:
    """The test can fail: the palette before (ColorBrewer Dark2 + Paired by module index) put
    two modules of a six-module ring within a few units for deuteranopes."""
    old = ["#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02"]
    assert min_difference(old, "deuteranopia") < MIN_MODULE_DE


def test_the_azimuth_map_is_cyclic_and_in_gamut() -> None:
    assert module_colour(0.0) == module_colour(2 * math.pi)
    for g in np.linspace(0, 2 * math.pi, 73):
        lab = np.asarray(azimuth_lab(float(g)))
        back = srgb_to_lab(lab_to_srgb(lab))  # no clipping: the map stays inside sRGB
        assert delta_e_2000(lab, back) < 0.5


def test_categories_and_controllers_stay_apart() -> None:
    for kind in (*RED_GREEN, None):
        assert min_difference(list(CATEGORY_COLOURS), kind) >= MIN_CATEGORY_DE
        assert min_difference(list(CONTROLLER_COLOURS.values()), kind) >= 2 * MIN_CATEGORY_DE
