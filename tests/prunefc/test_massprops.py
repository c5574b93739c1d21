"""Mass properties (eqs. 6-10) against an independent direct sum written here."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from prunefc.airframe import AirframeError, load_airframe
from prunefc.massprops import body_inertia, mass_properties

AF = load_airframe("paper")


def _box(m, a, b, c):
    """Cuboid a (along its own x) x b x c about its centre."""
    return m / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


def _disc(m, r, h):
    return m / 12.0 * np.diag([3 * r * r + h * h, 3 * r * r + h * h, 6 * r * r])


def _direct(af, lengths, folds):
    """Every part's inertia about the body origin, summed, then moved to the CoG once.

    A different route from prunefc.massprops (which moves each part to the CoG);
    the arm direction comes from eq. 13's printed form, not from an azimuth.
    """
    parts = [(af.body_mass, np.asarray(af.body_cog, float), body_inertia(af))]
    for i in range(4):
        a = math.pi / 4 - folds[i]
        if i in (0, 2):
            ph = a + i / 2 * math.pi
            e = np.array([-math.cos(ph), math.sin(ph), 0.0])
        else:
            ph = a + (i - 1) / 2 * math.pi
            e = np.array([-math.sin(ph), -math.cos(ph), 0.0])
        # rotation taking the part's x axis onto e (about z)
        rot = np.array([[e[0], -e[1], 0.0], [e[1], e[0], 0.0], [0.0, 0.0, 1.0]])
        l = lengths[i]
        parts.append((af.arm_mass, e * l / 2, rot @ _box(af.arm_mass, l, af.arm_width, af.arm_height) @ rot.T))
        parts.append((af.motor_mass, e * l, _disc(af.motor_mass, af.motor_radius, af.motor_height)))
        parts.append((af.rotor_mass, e * l, _disc(af.rotor_mass, af.rotor_radius, af.rotor_height)))
        parts.append((af.elo_mass, e * af.elo_offset, rot @ _box(af.elo_mass, *af.elo_size) @ rot.T))
    m = sum(p[0] for p in parts)
    c = sum(p[0] * p[1] for p in parts) / m
    about_origin = sum(i + mm * (r @ r * np.eye(3) - np.outer(r, r)) for mm, r, i in parts)
    return m, c, about_origin - m * (c @ c * np.eye(3) - np.outer(c, c))


def test_inertia_matches_direct_sum_over_random_arm_states():
    rng = np.random.default_rng(11)
    for _ in range(200):
        l = rng.uniform(AF.arm_length_min, AF.arm_length_max, 4)
        d = rng.uniform(AF.fold_min, AF.fold_max, 4)
        m, cog, inertia = mass_properties(AF, l, d)
        m2, cog2, inertia2 = _direct(AF, l, d)
        assert m == pytest.approx(m2, rel=1e-14)
        np.testing.assert_allclose(cog, cog2, rtol=0, atol=1e-12)
        scale = np.abs(inertia2).max()
        assert np.abs(inertia - inertia2).max() <= 1e-9 * scale
        np.testing.assert_allclose(inertia, inertia.T, rtol=0, atol=1e-14 * scale)
        assert np.all(np.linalg.eigvalsh(inertia) > 0)


@pytest.mark.parametrize("length", [0.15, 0.18, 0.2, 0.25])
@pytest.mark.parametrize("fold_deg", [-45.0, -20.0, 0.0, 30.0, 45.0])
def test_symmetric_four_arm_deformation_keeps_cog_and_diagonal_inertia(length, fold_deg):
    m, cog, inertia = mass_properties(AF, [length] * 4, [math.radians(fold_deg)] * 4)
    np.testing.assert_allclose(cog, 0.0, atol=1e-15)
    off = inertia - np.diag(np.diag(inertia))
    assert np.abs(off).max() <= 1e-12 * inertia[2, 2]
    assert inertia[0, 0] == pytest.approx(inertia[1, 1], rel=1e-12)


def test_extension_increases_inertia_monotonically():
    izz = [mass_properties(AF, [l] * 4, [0.0] * 4)[2][2, 2] for l in np.linspace(0.15, 0.25, 6)]
    assert np.all(np.diff(izz) > 0)


@pytest.mark.parametrize("arm", range(4))
def test_one_arm_extended_moves_cog_toward_that_rotor(arm):
    lengths = [0.2] * 4
    lengths[arm] = 0.25
    _, cog, _ = mass_properties(AF, lengths, [0.0] * 4)
    from prunefc.geometry import rotor_positions
    rotor = rotor_positions(lengths, [0.0] * 4)[arm]
    assert cog @ rotor > 0
    assert abs(np.cross(cog, rotor)[2]) <= 1e-12 * np.linalg.norm(cog) * np.linalg.norm(rotor)
    # magnitude: the moving masses are half the arm plus motor and rotor at the tip
    shift = (AF.arm_mass / 2 + AF.motor_mass + AF.rotor_mass) * 0.05 / AF.total_mass
    assert np.linalg.norm(cog) == pytest.approx(shift, rel=1e-12)


def test_one_arm_folded_moves_cog_sideways():
    folds = [0.0, 0.0, 0.0, math.radians(45)]     # rotor 4 (front-right) turns to the right side
    _, cog, inertia = mass_properties(AF, [0.2] * 4, folds)
    assert cog[1] > 0 and cog[0] < 0
    assert abs(inertia[0, 1]) > 1e-6


def test_too_small_nominal_inertia_is_an_airframe_error():
    bad = dataclasses.replace(AF, nominal_inertia=(0.01, 0.01, 0.01))
    with pytest.raises(AirframeError, match="nominal_inertia"):
        body_inertia(bad)
