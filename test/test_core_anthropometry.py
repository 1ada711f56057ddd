"""Subject scaling against the thesis's own numbers (chapter III, tables 3.6-3.18, 4.2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from legfoot_ros.core import InvalidSubjectError, scale_subject

# Anderson & Pandy's reference subject (table 3.6 and section 3.2.2): 71.0052 kg, 1.77 m, 0.27 m
AP_MASS, AP_HEIGHT, AP_FOOT = 71.0052, 1.77, 0.27


def test_segment_masses_reproduce_anderson_and_pandy():
    """Table 3.18's mass percentages give back Anderson & Pandy's masses (table 3.6) for their
    subject: toes 0.2051 kg, hind-foot (mid/fore-foot + rear-foot) 1.20 kg, leg 3.510 kg."""
    a = scale_subject(AP_MASS, AP_HEIGHT, AP_FOOT, "right")
    s = a.segments
    assert s["toes"].mass_kg == pytest.approx(0.2051, abs=5e-4)
    assert s["midfoot"].mass_kg + s["rearfoot"].mass_kg == pytest.approx(1.20, abs=5e-3)
    assert s["leg"].mass_kg == pytest.approx(3.510, abs=5e-3)
    # split segments: two coincident bodies of half mass and half inertia
    for seg, halves in (("midfoot", ("midfoot_a", "midfoot_b")), ("leg", ("leg_a", "leg_b"))):
        for h in halves:
            assert a.body(h).mass_kg == pytest.approx(s[seg].mass_kg / 2)
            assert np.allclose(a.body(h).inertia_kgm2, s[seg].inertia_kgm2 / 2)


def test_inertias_use_the_squared_radius_of_gyration():
    """I = m (r% L)^2 (MODEL-NOTES 1) reproduces table 3.15/3.16 for the reference subject:
    toes 0.0001/0.0001/0.0002, rear-foot ~0.0004/0.001/0.001 (table 3.16), leg about x
    0.047 kg m²; the printed formula m·r%·L would be about nine times larger."""
    a = scale_subject(AP_MASS, AP_HEIGHT, AP_FOOT, "right")
    s = a.segments
    assert np.allclose(s["toes"].inertia_kgm2, [0.0001, 0.0001, 0.0002], atol=6e-5)
    assert np.allclose(s["rearfoot"].inertia_kgm2, [0.0004, 0.001, 0.001], atol=1.5e-4)
    assert s["leg"].inertia_kgm2[0] == pytest.approx(0.0477, rel=0.03)
    linear = s["leg"].mass_kg * 0.2711 * s["leg"].length_m
    assert linear > 8 * s["leg"].inertia_kgm2[0]


def test_geometry_is_consistent_with_the_thesis_vectors():
    """The two-segment hind-foot of Anderson & Pandy is recovered: the mass-weighted centre of
    mass of mid/fore-foot and rear-foot is CM0 = (13.30, 0, -19.00) % L_f from the talocrural
    joint (table 3.12) and the MTP joint is r_0J1 = (36.3, 0, -14.07) % L_f from CM0; the
    segment slopes of MODEL-NOTES item 15 (P6->P5 rises ~13°, P4->P3 falls ~23°)."""
    a = scale_subject(87.0, 1.87, 0.27, "right")
    p, lf = a.points, 0.27
    m2, m3 = a.segments["midfoot"].mass_kg, a.segments["rearfoot"].mass_kg
    cm2, cm3 = a.body("midfoot_a").com_m, a.body("rearfoot").com_m
    cm0 = (m2 * cm2 + m3 * cm3) / (m2 + m3)
    assert np.allclose(cm0 / lf * 100, [13.30, 0.0, -19.00], atol=0.02)
    assert np.allclose((p["P3"] - cm0) / lf * 100, [36.3, 0.0, -14.07], atol=0.02)
    rise = math.degrees(math.atan2(p["P5"][2] - p["P6"][2], p["P5"][0] - p["P6"][0]))
    fall = math.degrees(math.atan2(p["P3"][2] - p["P4"][2], p["P3"][0] - p["P4"][0]))
    assert rise == pytest.approx(12.7, abs=0.5)
    assert fall == pytest.approx(-23.1, abs=0.5)
    assert np.linalg.norm(p["P1"] - p["P2"]) == pytest.approx(0.27 * lf)
    for name, v in a.vectors.items():
        assert np.linalg.norm(v) == pytest.approx(1.0), name
    assert abs(a.vectors["v3"] @ a.vectors["v4"]) < 1e-15  # universal joint axes orthogonal
    assert abs(a.vectors["v3"] @ (p["P3"] - p["P4"])) < 1e-15  # MODEL-NOTES 14


def test_left_leg_is_the_mirror_of_the_right():
    """Left points and vectors are the right ones with y negated; masses and inertias equal."""
    r = scale_subject(60.0, 1.65, 0.24, "right")
    left = scale_subject(60.0, 1.65, 0.24, "left")
    m = np.array([1.0, -1.0, 1.0])
    for k in r.points:
        assert np.allclose(left.points[k], r.points[k] * m)
    for k in r.vectors:
        assert np.allclose(left.vectors[k], r.vectors[k] * m)
    for br, bl in zip(r.bodies, left.bodies):
        assert br.mass_kg == bl.mass_kg and np.allclose(br.inertia_kgm2, bl.inertia_kgm2)


@pytest.mark.parametrize("args, argument", [
    ((0.0, 1.8, 0.27, "right"), "mass_kg"),
    ((-5.0, 1.8, 0.27, "right"), "mass_kg"),
    ((float("nan"), 1.8, 0.27, "right"), "mass_kg"),
    ((float("inf"), 1.8, 0.27, "right"), "mass_kg"),
    ((80.0, 0.0, 0.27, "right"), "height_m"),
    ((80.0, 180.0, 0.27, "right"), "height_m"),  # centimetres by mistake
    ((80.0, 1.8, -0.27, "right"), "foot_length_m"),
    ((80.0, 1.5, 0.40, "right"), "foot_length_m"),  # implausible for the height
    ((80.0, 1.8, 0.27, "middle"), "side"),
])
def test_bad_subject_parameters_are_refused_by_name(args, argument):
    """Zero, negative, non-finite, out-of-range values and an unknown side raise
    InvalidSubjectError whose message names the argument and what was expected."""
    with pytest.raises(InvalidSubjectError) as err:
        scale_subject(*args)
    assert err.value.argument == argument
    assert str(err.value).startswith(argument) and "expected" in str(err.value)
