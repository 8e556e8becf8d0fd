"""Eq. (1) and (2), ch. II."""

import math

import numpy as np
import pytest

from pneumactl.physics.friction import asymmetric_friction, sat1, sat2, stribeck_friction


def test_sat_functions():
    assert list(sat1(np.sign([-2.0, 0.0, 3.0]))) == [0.0, 0.0, 1.0]
    assert list(sat2(np.sign([-2.0, 0.0, 3.0]))) == [-1.0, 0.0, 0.0]


def test_asymmetric_friction_eq2():
    # the converged estimates of Fig. 2-6: F_cpos = 4.2 N, F_cneg = 4.1 N
    assert asymmetric_friction(0.1, 10.0, 4.2, 4.1) == pytest.approx(1.0 + 4.2)
    assert asymmetric_friction(-0.1, 10.0, 4.2, 4.1) == pytest.approx(-1.0 - 4.1)
    assert asymmetric_friction(0.0, 10.0, 4.2, 4.1) == 0.0


def test_stribeck_eq1():
    fc, fs, vs, fv = 3.0, 2.0, 0.01, 5.0
    assert stribeck_friction(1e-9, fc, fs, vs, fv) == pytest.approx(fc + fs, rel=1e-6)  # breakaway
    v = 0.02
    assert stribeck_friction(v, fc, fs, vs, fv) == pytest.approx(fc + fs * math.exp(-4.0) + fv * v)
    assert stribeck_friction(-v, fc, fs, vs, fv) == pytest.approx(-stribeck_friction(v, fc, fs, vs, fv))
