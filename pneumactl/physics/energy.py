"""Conservative energy of the pneumatic oscillator (ch. IV, Eq. 3-18 and 73).

x is the position of the moving body (the cylinder housing of the hopper, the
cart of the horizontal oscillator) from the equilibrium x = 0 where the chambers
hold V_mida, V_midb at P_a0, P_b0.  Gravity g = 0 gives the horizontal case.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Oscillator:
    """The parameters every relation below needs (SI)."""

    mass_kg: float  # M: the body the chambers accelerate
    a_a_m2: float
    a_b_m2: float
    v_mid_a_m3: float
    v_mid_b_m3: float
    gamma: float
    p_atm_pa: float
    g_m_s2: float  # 9.81 for the vertical hopper, 0 for the horizontal oscillator

    @property
    def a_r_m2(self) -> float:
        return self.a_a_m2 - self.a_b_m2

    @property
    def rod_and_weight_n(self) -> float:
        """P_atm A_r + M g, the constant load of Eq. (8)-(15), ch. IV."""
        return self.p_atm_pa * self.a_r_m2 + self.mass_kg * self.g_m_s2


def chamber_potential_energy(p_pa, v_m3, p_atm_pa: float, gamma: float):
    """PE = P V / (1 - gamma) [(P/Patm)^((1-gamma)/gamma) - 1] [J], Eq. (3), ch. IV."""
    p = np.asarray(p_pa, dtype=float)
    e = p * v_m3 / (1.0 - gamma) * ((p / p_atm_pa) ** ((1.0 - gamma) / gamma) - 1.0)  # Eq. (3), ch. IV
    return e if e.ndim else float(e)


def equilibrium_pb0(p_a0_pa: float, osc: Oscillator) -> float:
    """P_b0 from the static balance of Eq. (8), ch. IV (Eq. 77's form when g = 0)."""
    return (p_a0_pa * osc.a_a_m2 - osc.rod_and_weight_n) / osc.a_b_m2  # Eq. (8), ch. IV


def adiabatic_pressures(x_m, p_a0_pa: float, p_b0_pa: float, osc: Oscillator):
    """(P_a, P_b) of sealed chambers at x, Eq. (6)-(7), ch. IV."""
    x = np.asarray(x_m, dtype=float)
    p_a = p_a0_pa * (osc.v_mid_a_m3 / (osc.v_mid_a_m3 + osc.a_a_m2 * x)) ** osc.gamma  # Eq. (6), ch. IV
    p_b = p_b0_pa * (osc.v_mid_b_m3 / (osc.v_mid_b_m3 - osc.a_b_m2 * x)) ** osc.gamma  # Eq. (7), ch. IV
    return p_a, p_b


def pe_a(x_m, p_a0_pa: float, osc: Oscillator):
    """PEa(x) [J], Eq. (16), ch. IV."""
    x = np.asarray(x_m, dtype=float)
    v_a = osc.v_mid_a_m3 + osc.a_a_m2 * x
    ratio = (osc.v_mid_a_m3 / v_a) ** osc.gamma
    g = osc.gamma
    e = (p_a0_pa * v_a / (1.0 - g)) * ratio * (((p_a0_pa / osc.p_atm_pa) * ratio) ** ((1.0 - g) / g) - 1.0)  # Eq. (16), ch. IV
    return e if e.ndim else float(e)


def pe_b(x_m, p_b0_pa: float, osc: Oscillator):
    """PEb(x) [J], Eq. (17), ch. IV."""
    x = np.asarray(x_m, dtype=float)
    v_b = osc.v_mid_b_m3 - osc.a_b_m2 * x
    ratio = (osc.v_mid_b_m3 / v_b) ** osc.gamma
    g = osc.gamma
    e = (p_b0_pa * v_b / (1.0 - g)) * ratio * (((p_b0_pa / osc.p_atm_pa) * ratio) ** ((1.0 - g) / g) - 1.0)  # Eq. (17), ch. IV
    return e if e.ndim else float(e)


def pe_r(x_m, osc: Oscillator, x0_m: float = 0.0):
    """PEr(x) = Patm A_r (x - x0) [J], Eq. (18) and (73), ch. IV."""
    return osc.p_atm_pa * osc.a_r_m2 * (np.asarray(x_m, dtype=float) - x0_m)  # Eq. (18), ch. IV


def oscillator_energy(x_m, xdot_m_s, p_a0_pa: float, osc: Oscillator):
    """Total conservative energy E [J] of the sealed oscillator, Eq. (3), ch. IV.

    With g = 0 this is Eq. (73), ch. IV (x0 = 0).  P_b0 follows from Eq. (8).
    """
    p_b0 = equilibrium_pb0(p_a0_pa, osc)
    x = np.asarray(x_m, dtype=float)
    ke = 0.5 * osc.mass_kg * np.asarray(xdot_m_s, dtype=float) ** 2
    return (ke + pe_a(x, p_a0_pa, osc) + pe_b(x, p_b0, osc) + pe_r(x, osc)
            + osc.mass_kg * osc.g_m_s2 * x)  # Eq. (3), ch. IV


def return_force(x_m, p_a0_pa: float, osc: Oscillator):
    """F_R(x) [N], the nonlinear spring force of Eq. (12), ch. IV (M x'' + F_R = 0)."""
    x = np.asarray(x_m, dtype=float)
    rb = (osc.v_mid_b_m3 / (osc.v_mid_b_m3 - osc.a_b_m2 * x)) ** osc.gamma
    ra = (osc.v_mid_a_m3 / (osc.a_a_m2 * x + osc.v_mid_a_m3)) ** osc.gamma
    f = p_a0_pa * osc.a_a_m2 * (rb - ra) + osc.rod_and_weight_n * (1.0 - rb)  # Eq. (12), ch. IV
    return f if f.ndim else float(f)


def stiffness(p_a0_pa: float, osc: Oscillator) -> float:
    """Linearised stiffness K_stiff = dF_R/dx at x = 0 [N/m], Eq. (13), ch. IV."""
    return osc.gamma * (p_a0_pa * osc.a_a_m2 * (osc.a_a_m2 / osc.v_mid_a_m3 + osc.a_b_m2 / osc.v_mid_b_m3)
                        - osc.rod_and_weight_n * osc.a_b_m2 / osc.v_mid_b_m3)  # Eq. (13), ch. IV


def pa0_for_stiffness(k_stiff_n_m: float, osc: Oscillator) -> float:
    """Equilibrium pressure P_a0 [Pa] giving a desired K_stiff, Eq. (15), ch. IV."""
    return ((k_stiff_n_m / osc.gamma + osc.rod_and_weight_n * osc.a_b_m2 / osc.v_mid_b_m3)
            / (osc.a_a_m2 * (osc.a_a_m2 / osc.v_mid_a_m3 + osc.a_b_m2 / osc.v_mid_b_m3)))  # Eq. (15), ch. IV
