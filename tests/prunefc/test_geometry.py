"""Rotor geometry (eq. 13) and the wrench map, against direct sums written here."""
from __future__ import annotations

import math

import numpy as np
import pytest

from prunefc.airframe import load_airframe
from prunefc.geometry import (
    MIN_SINGULAR_VALUE,
    REACTION_SIGN,
    SPIN_SIGN,
    min_singular_value,
    rotor_positions,
    wrench_map,
    wrench_map_for,
)

AF = load_airframe("paper")


def test_nominal_x_layout_quadrants():
    pos = rotor_positions([0.2] * 4, [0.0] * 4)
    # FRD: x forward, y right.  1 back-right, 2 back-left, 3 front-left, 4 front-right
    signs = np.sign(pos[:, :2])
    np.testing.assert_array_equal(signs, [[-1, 1], [-1, -1], [1, -1], [1, 1]])
    np.testing.assert_allclose(np.linalg.norm(pos, axis=1), 0.2, rtol=1e-15)
    np.testing.assert_allclose(np.abs(pos[:, :2]), 0.2 / math.sqrt(2), rtol=1e-14)
    assert np.all(pos[:, 2] == 0.0)


def test_eq13_printed_form_over_random_states():
    rng = np.random.default_rng(5)
    for _ in range(50):
        l = rng.uniform(0.15, 0.25, 4)
        d = rng.uniform(-math.pi / 4, math.pi / 4, 4)
        a = math.pi / 4 - d
        expect = np.array([
            l[0] * np.array([-math.cos(a[0]), math.sin(a[0]), 0.0]),
            l[1] * np.array([-math.sin(a[1]), -math.cos(a[1]), 0.0]),
            l[2] * np.array([-math.cos(a[2] + math.pi), math.sin(a[2] + math.pi), 0.0]),
            l[3] * np.array([-math.sin(a[3] + math.pi), -math.cos(a[3] + math.pi), 0.0]),
        ])
        np.testing.assert_allclose(rotor_positions(l, d), expect, atol=1e-15)


def test_equal_fold_turns_the_whole_x_about_z():
    # every arm turns by +delta about z_B (alpha = pi/4 - delta)
    base = rotor_positions([0.2] * 4, [0.0] * 4)
    d = 0.3
    rz = np.array([[math.cos(d), -math.sin(d), 0], [math.sin(d), math.cos(d), 0], [0, 0, 1]])
    np.testing.assert_allclose(rotor_positions([0.2] * 4, [d] * 4), base @ rz.T, atol=1e-15)


def test_wrench_map_is_the_direct_sum_of_rotor_forces_and_moments():
    rng = np.random.default_rng(7)
    for _ in range(50):
        l = rng.uniform(0.15, 0.25, 4)
        d = rng.uniform(-math.pi / 4, math.pi / 4, 4)
        n2 = rng.uniform(0, 1800, 4) ** 2
        pos = rotor_positions(l, d)
        force = np.zeros(3)
        moment = np.zeros(3)
        for i in range(4):
            t = np.array([0.0, 0.0, -AF.kf * n2[i]])
            force += t
            moment += np.cross(pos[i], t)
            moment[2] += REACTION_SIGN[i] * AF.km * n2[i]
        expect = np.array([-force[2], *moment])
        got = wrench_map_for(AF, l, d) @ n2
        np.testing.assert_allclose(got, expect, rtol=1e-12, atol=1e-12 * abs(expect[0]))


def test_right_rotors_roll_left_and_front_rotors_pitch_up():
    c = wrench_map_for(AF, [0.2] * 4, [0.0] * 4)
    # more thrust on the right side (rotors 1, 4: y > 0) -> negative roll (left wing down)
    assert c[1, 0] < 0 and c[1, 3] < 0 and c[1, 1] > 0 and c[1, 2] > 0
    # more thrust at the front (3, 4: x > 0) -> positive pitch (nose up)
    assert c[2, 2] > 0 and c[2, 3] > 0 and c[2, 0] < 0 and c[2, 1] < 0
    # rotors 1, 3 spin CCW seen from above: their reaction torque is +z (yaw right)
    np.testing.assert_array_equal(np.sign(c[3]), [1, -1, 1, -1])
    np.testing.assert_array_equal(SPIN_SIGN, -REACTION_SIGN)


def test_singularity_guard_flags_all_arms_on_one_line():
    healthy = min_singular_value(wrench_map_for(AF, [0.2] * 4, [0.0] * 4), 0.2)
    assert healthy > 10 * MIN_SINGULAR_VALUE
    # the paper's singular configuration: alpha = (0, 90, 0, 90) deg, i.e. delta = (45, -45, 45, -45)
    q = math.pi / 4
    bad = min_singular_value(wrench_map_for(AF, [0.2] * 4, [q, -q, q, -q]), 0.2)
    assert bad < 1e-12


def test_wrench_map_takes_positions_as_given():
    pos = np.array([[1.0, 2.0, 0.0], [0, 0, 0], [0, 0, 0], [0, 0, 0]])
    c = wrench_map(2.0, 0.5, pos)
    np.testing.assert_allclose(c[:, 0], [2.0, -4.0, 2.0, 0.5])
    with pytest.raises(Exception):
        wrench_map(2.0, 0.5, np.zeros((3, 3)))
