"""Eq. (6)-(10), ch. II and ISO 6358: continuity, zero flow, monotonicity, sign convention."""

import math

import numpy as np
import pytest

from pneumactl.physics.iso6358 import (
    LAMINAR_RATIO,
    cf_area_from_sonic_conductance,
    iso6358_mass_flow,
    sonic_conductance_from_cf_area,
)
from pneumactl.physics.orifice import chamber_mass_flow, flow_constants, psi

CF, T, PS, PATM = 0.2939, 293.0, 701325.0, 101325.0


def test_psi_continuous_at_the_choke_ratio():
    _, _, cr = flow_constants()
    pu = 6e5
    below = psi(pu, pu * cr * (1 - 1e-9), CF, T)
    above = psi(pu, pu * cr * (1 + 1e-9), CF, T)
    assert above == pytest.approx(below, rel=1e-7)
    # and the unchoked branch peaks at the choke ratio (the choked value is its maximum)
    ratios = np.linspace(cr, 0.999, 500)
    assert np.all(np.diff(psi(pu, pu * ratios, CF, T)) < 0)


def test_psi_zero_at_equal_pressures_and_reverse():
    assert psi(5e5, 5e5, CF, T) == 0.0
    assert psi(4e5, 5e5, CF, T) == 0.0


def test_psi_choked_value_is_c1_cf_pu_over_sqrt_t():
    c1, _, _ = flow_constants()
    assert psi(6e5, 1e5, CF, T) == pytest.approx(c1 * CF * 6e5 / math.sqrt(T), rel=1e-12)


def test_chamber_flow_monotone_in_area_with_the_sign_convention():
    areas = np.linspace(-6e-6, 6e-6, 241)
    for p in (1.2e5, 3e5, 6.5e5):
        mdot = chamber_mass_flow(areas, p, PS, PATM, CF, T)
        assert np.all(np.diff(mdot) > 0)  # strictly increasing across zero
        assert np.all(mdot[areas > 0] > 0)  # positive area fills from the supply (Eq. 8)
        assert np.all(mdot[areas < 0] < 0)  # negative area vents to the exhaust
        assert chamber_mass_flow(0.0, p, PS, PATM, CF, T) == 0.0


def test_iso6358_continuous_at_b_and_at_the_laminar_ratio():
    c, b = 3e-9, 0.3
    pu = 6e5
    for r in (b, LAMINAR_RATIO):
        lo = iso6358_mass_flow(pu, pu * r * (1 - 1e-10), c, b, T)
        hi = iso6358_mass_flow(pu, pu * r * (1 + 1e-10), c, b, T)
        assert hi == pytest.approx(lo, rel=1e-5)
    assert iso6358_mass_flow(pu, pu, c, b, T) == 0.0
    ratios = np.linspace(0.0, 1.0, 1001)
    q = iso6358_mass_flow(pu, pu * ratios, c, b, T)
    assert np.all(np.diff(q) <= 0)
    # finite slope at r -> 1: above the laminar ratio the flow is linear in (1 - r),
    # where the bare ellipse's slope would grow without bound
    deltas = np.array([1e-4, 1e-5, 1e-6])
    slopes = iso6358_mass_flow(pu, pu * (1 - deltas), c, b, T) / deltas
    assert np.allclose(slopes, slopes[0], rtol=1e-9)


def test_iso_and_cf_area_forms_agree_when_choked():
    cf_area = CF * 2 * math.pi * 1e-6
    c = sonic_conductance_from_cf_area(cf_area)
    assert cf_area_from_sonic_conductance(c) == pytest.approx(cf_area, rel=1e-12)
    for t in (273.0, 293.0, 323.0):
        iso = iso6358_mass_flow(6e5, 1e5, c, 0.5, t)
        saint_venant = cf_area * psi(6e5, 1e5, 1.0, t)
        assert iso == pytest.approx(saint_venant, rel=1e-12)
