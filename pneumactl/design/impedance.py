"""Impedance-control set-points (ch. III Addendum A2, Eq. 52-57)."""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class ImpedanceTarget:
    """Target inertia, damping and stiffness of Eq. (52), ch. III."""

    m_kg: float
    b_n_s_m: float
    k_n_m: float
    zeta: float
    omega_n_rad_s: float


def impedance_target(m_kg: float, omega_n_rad_s: float, zeta: float) -> ImpedanceTarget:
    """b and k for a target mass with the natural frequency and damping ratio of
    m s^2 + b s + k (Eq. 52, ch. III): k = m wn^2, b = 2 zeta wn m.

    The paper's three sets (ch. III A3: zeta = 5, wn = 40 rad/s) are m = 0.5, 1, 2 kg
    with b = 200, 400, 800 N s/m and k = 800, 1600, 3200 N/m.
    """
    k = m_kg * omega_n_rad_s**2
    b = 2.0 * zeta * omega_n_rad_s * m_kg
    return ImpedanceTarget(m_kg, b, k, zeta, omega_n_rad_s)


@dataclass(frozen=True)
class PressureSetpoints:
    f_d_n: float
    p_sum_pa: float
    p_ad_pa: float
    p_bd_pa: float

    def to_json(self) -> dict:
        return asdict(self)


def chamber_setpoints(f_d_n: float, p_sum_pa: float, a_a_m2: float, a_b_m2: float,
                      p_atm_pa: float) -> PressureSetpoints:
    """Desired chamber pressures for a force F_d at a fixed pressure sum, Eq. (57), ch. III."""
    a_r = a_a_m2 - a_b_m2
    p_ad = (f_d_n + p_sum_pa * a_b_m2 + p_atm_pa * a_r) / (a_a_m2 + a_b_m2)  # Eq. (57), ch. III
    p_bd = p_sum_pa - p_ad  # Eq. (55), ch. III
    return PressureSetpoints(f_d_n, p_sum_pa, p_ad, p_bd)
