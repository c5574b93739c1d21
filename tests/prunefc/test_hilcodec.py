"""The per-tick plain-float codec paths against the numpy reference functions, bit for bit."""
from __future__ import annotations

import math

import numpy as np
import pytest

from prunefc import hilcodec
from prunefc.airframe import load_airframe

AF = load_airframe("paper")
EDGE = [0.0, -0.0, 1.0, 0.5, -1e-40, 1e-45, 1.5, -3.0, 0.9999999, 3.4e38, math.nan, math.inf, -math.inf]


def _bits(a) -> np.ndarray:
    return np.asarray(a, dtype=np.float64).view(np.int64)


def _cases() -> list[list[float]]:
    rng = np.random.default_rng(3)
    return [[a, b, a, b] for a in EDGE for b in EDGE] + rng.normal(0.5, 1.0, (500, 4)).tolist()


def test_rotor_controls_equal_the_numpy_encoding_bit_for_bit():
    """Commands in rad/s (as the C kernels give them, float32, and as float64) -> the same 16 wire values."""
    for c in _cases():
        for dtype in (np.float32, np.float64):
            cmd = np.asarray(np.asarray(c) * AF.speed_max, dtype=dtype)
            got = hilcodec.rotor_controls(cmd, AF.speed_max)
            want = hilcodec.encode_rotor_controls(cmd, AF.speed_max)
            assert len(got) == 16
            assert np.array_equal(np.asarray(got, np.float32).view(np.int32), want.view(np.int32)), c


def test_rotor_commands_equal_the_numpy_decoding_bit_for_bit():
    for c in _cases():
        c32 = np.asarray(c, dtype=np.float32).tolist()          # what a float32 field unpacks to
        got = hilcodec.rotor_commands(c32 + [0.0] * 12, AF.speed_max)
        want = hilcodec.decode_rotor_controls(c32 + [0.0] * 12, AF.speed_max)
        assert np.array_equal(_bits(got), _bits(want)), c32


def test_the_per_tick_codec_is_the_c_one_when_built():
    pytest.importorskip("prunefc._hilcodec")
    assert hilcodec.rotor_controls.__module__ == hilcodec.rotor_commands.__module__ == "prunefc._hilcodec"


def test_arm_commands_of_float32_outputs_are_their_float64_values():
    rng = np.random.default_rng(5)
    for _ in range(200):
        lengths = rng.uniform(0.1, 0.5, 4).astype(np.float32)
        folds = rng.uniform(-1.6, 1.6, 4).astype(np.float32)
        got = hilcodec.arm_commands(lengths, folds)
        ref = (lengths.astype(np.float64), folds.astype(np.float64))
        for g, r in zip(got, ref):
            assert np.array_equal(_bits(g), _bits(r))
    # anything that is not a float32 array still goes through the wire's float32 rounding
    l64, f64 = hilcodec.arm_commands([0.1, 0.2, 0.3, 0.4], np.zeros(4))
    assert l64.dtype == np.float64 and l64[0] == float(np.float32(0.1)) != 0.1
