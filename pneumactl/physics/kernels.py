"""Scalar, compiled forms of the flow and friction relations, for the simulation
and control loops (numba).  Each mirrors a numpy function of this package and
cites the same equation; `tests/test_kernels.py` checks that they agree.
"""

from __future__ import annotations

import math

from .._jit import njit


@njit(cache=True, fastmath=True)
def psi(p_up, p_down, cf, temperature, k, c1, c2, cr):
    """Area-normalised mass flow [kg/(s m^2)], Eq. (9), ch. II; c1, c2, cr from Eq. (10)."""
    if p_up <= 0.0 or p_down >= p_up:
        return 0.0
    ratio = p_down / p_up
    scale = cf * p_up / math.sqrt(temperature)
    if ratio <= cr:
        return c1 * scale  # Eq. (9), ch. II, choked
    r_1k = math.exp(math.log(ratio) / k)  # r^(1/k); r^((k-1)/k) = r / r^(1/k)
    return c2 * scale * r_1k * math.sqrt(max(1.0 - ratio / r_1k, 0.0))  # Eq. (9), ch. II, unchoked


@njit(cache=True, fastmath=True)
def chamber_mass_flow(area, p, p_supply, p_exhaust, cf, temperature, k, c1, c2, cr):
    """Mass flow into a chamber through a signed area [kg/s], Eq. (6)-(8), ch. II."""
    if area >= 0.0:
        return area * psi(p_supply, p, cf, temperature, k, c1, c2, cr)  # Eq. (8), ch. II: A >= 0, Psi(Ps, P)
    return area * psi(p, p_exhaust, cf, temperature, k, c1, c2, cr)  # Eq. (8), ch. II: A < 0, Psi(P, Patm)


@njit(cache=True, fastmath=True)
def sgn(v):
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return 0.0


@njit(cache=True)
def interp(x, xp, fp):
    """np.interp(x, xp, fp) for one x, the same value to the bit (xp increasing; the last j with
    xp[j] <= x, as numpy's and numba's search give). numba's np.interp of a scalar allocates an
    array per call and took 1.3 s of a first run's compile; this one is bisection and a line."""
    n = xp.shape[0]
    if math.isnan(x):
        return x
    if x > xp[n - 1]:
        return fp[n - 1]
    if x < xp[0]:
        return fp[0]
    lo, hi = 0, n  # the first index with xp > x lies in (lo, hi]
    while lo < hi:
        mid = lo + ((hi - lo) >> 1)
        if x >= xp[mid]:
            lo = mid + 1
        else:
            hi = mid
    j = lo - 1
    if j == n - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    y = slope * (x - xp[j]) + fp[j]
    if math.isnan(y):  # (as numpy: from the other end, then a flat piece's value)
        y = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(y) and fp[j] == fp[j + 1]:
            y = fp[j]
    return y


STRIBECK_NEGLIGIBLE = 50.0  # (v / v_s)^2 beyond which exp(-(v / v_s)^2) < 2e-22


@njit(cache=True, fastmath=True)
def sliding_friction(v, model, viscous, coulomb_pos, coulomb_neg, stribeck, stribeck_velocity):
    """Friction force [N] while sliding: Eq. (2), ch. II (model 0), Eq. (1), ch. II (model 1), or
    Eq. (1) with the asymmetric Coulomb levels of Eq. (2) (model 2: a plant's own friction).

    For Eq. (1) the Coulomb level is ``coulomb_pos`` (symmetric)."""
    s = sgn(v)
    if model == 0:
        return viscous * v + coulomb_pos * max(s, 0.0) + coulomb_neg * min(s, 0.0)  # Eq. (2), ch. II
    u2 = (v / stribeck_velocity) ** 2
    # beyond ~7 v_s the Stribeck excess is below 1e-21 of itself: skip the exponential (every derivative)
    excess = stribeck * math.exp(-u2) if u2 < STRIBECK_NEGLIGIBLE else 0.0
    if model == 1:
        return coulomb_pos * s + excess * s + viscous * v  # Eq. (1), ch. II
    if model == 2:  # Eq. (1) with the direction-dependent Coulomb levels of Eq. (2), ch. II
        return viscous * v + (coulomb_pos + excess) * max(s, 0.0) + (coulomb_neg + excess) * min(s, 0.0)
    return viscous * v + coulomb_pos * max(s, 0.0) + coulomb_neg * min(s, 0.0)  # Eq. (2), ch. II


@njit(cache=True)
def plant_mass_flow(area, p, p_supply, p_exhaust, cf, temperature, k, c1, c2, cr):
    """Eq. (6)-(8), ch. II with the reverse flows a real valve also passes: an open supply
    port lets a chamber above supply pressure blow back into the line, an open exhaust
    port lets a chamber below atmosphere draw air in.  (The controllers use Eq. 8 as is.)"""
    if area >= 0.0:
        if p <= p_supply:
            return area * psi(p_supply, p, cf, temperature, k, c1, c2, cr)  # Eq. (8): Psi(Ps, P)
        return -area * psi(p, p_supply, cf, temperature, k, c1, c2, cr)
    if p >= p_exhaust:
        return area * psi(p, p_exhaust, cf, temperature, k, c1, c2, cr)  # Eq. (8): Psi(P, Patm)
    return -area * psi(p_exhaust, p, cf, temperature, k, c1, c2, cr)
