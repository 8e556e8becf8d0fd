"""Static friction models of ch. II §2 (Eq. 1-2).

Forces are the friction force opposing motion, positive for positive velocity,
as they enter the open-loop dynamics F = M x'' + F_f(x') (Eq. 17, ch. II).
"""

from __future__ import annotations

import numpy as np


def sat1(sign_v):
    """sat1[sgn(v)] >= 0 of Eq. (2), ch. II: 1 for v > 0, else 0."""
    return np.maximum(sign_v, 0.0)


def sat2(sign_v):
    """sat2[sgn(v)] <= 0 of Eq. (2), ch. II: -1 for v < 0, else 0."""
    return np.minimum(sign_v, 0.0)


def stribeck_friction(v_m_s, coulomb_n: float, stribeck_n: float, stribeck_velocity_m_s: float,
                      viscous_n_s_m: float):
    """Coulomb + Stribeck + viscous friction [N], Eq. (1), ch. II."""
    v = np.asarray(v_m_s, dtype=float)
    s = np.sign(v)
    f = (coulomb_n * s + stribeck_n * np.exp(-((v / stribeck_velocity_m_s) ** 2)) * s
         + viscous_n_s_m * v)  # Eq. (1), ch. II
    return f if f.ndim else float(f)


def asymmetric_friction(v_m_s, viscous_n_s_m: float, coulomb_pos_n: float, coulomb_neg_n: float):
    """Viscous + direction-dependent Coulomb friction [N], Eq. (2), ch. II.

    ``coulomb_neg_n`` is a magnitude (the paper's F_cneg is reported as +4.1 N);
    sat2 supplies the sign.
    """
    v = np.asarray(v_m_s, dtype=float)
    s = np.sign(v)
    f = viscous_n_s_m * v + coulomb_pos_n * sat1(s) + coulomb_neg_n * sat2(s)  # Eq. (2), ch. II
    return f if f.ndim else float(f)


def stribeck_asymmetric_friction(v_m_s, viscous_n_s_m: float, coulomb_pos_n: float, coulomb_neg_n: float,
                                 stribeck_n: float, stribeck_velocity_m_s: float):
    """A plant's own friction [N]: the Stribeck term of Eq. (1) on the direction-dependent
    Coulomb levels of Eq. (2), ch. II (model 2 of the compiled plant)."""
    v = np.asarray(v_m_s, dtype=float)
    s = np.sign(v)
    excess = stribeck_n * np.exp(-((v / stribeck_velocity_m_s) ** 2))
    f = viscous_n_s_m * v + (coulomb_pos_n + excess) * sat1(s) + (coulomb_neg_n + excess) * sat2(s)
    return f if f.ndim else float(f)
