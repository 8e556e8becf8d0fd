"""Double-acting cylinder geometry and actuator force (Eq. 3, ch. II).

Position x is measured from mid-stroke (ch. II §5: "the middle point of the
cylinder stroke is defined as the zero position"), positive when chamber a (the
cap end, full bore) grows.  Chamber b is the annulus on the rod side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CylinderGeometry:
    bore_m: float
    rod_m: float
    stroke_m: float
    dead_volume_a_m3: float  # ports, tubing and cushion volume of chamber a
    dead_volume_b_m3: float

    @property
    def a_a_m2(self) -> float:
        return math.pi / 4.0 * self.bore_m**2

    @property
    def a_r_m2(self) -> float:
        return math.pi / 4.0 * self.rod_m**2

    @property
    def a_b_m2(self) -> float:
        return self.a_a_m2 - self.a_r_m2  # A_r = A_a - A_b, Eq. (3), ch. II

    @property
    def x_min_m(self) -> float:
        return -self.stroke_m / 2.0

    @property
    def x_max_m(self) -> float:
        return self.stroke_m / 2.0

    @property
    def v_mid_a_m3(self) -> float:
        """V_mida of Eq. (6), ch. IV: chamber a volume at x = 0."""
        return self.a_a_m2 * self.stroke_m / 2.0 + self.dead_volume_a_m3

    @property
    def v_mid_b_m3(self) -> float:
        return self.a_b_m2 * self.stroke_m / 2.0 + self.dead_volume_b_m3

    def volumes(self, x_m):
        """(V_a, V_b) [m^3] at position x (Eq. 10-11, ch. IV)."""
        x = np.asarray(x_m, dtype=float)
        v_a = self.a_a_m2 * x + self.v_mid_a_m3  # Eq. (10), ch. IV
        v_b = self.v_mid_b_m3 - self.a_b_m2 * x  # Eq. (11), ch. IV
        return v_a, v_b

    def volume_rates(self, xdot_m_s):
        """(dV_a/dt, dV_b/dt) [m^3/s] (Eq. 19-20, ch. III)."""
        return self.a_a_m2 * xdot_m_s, -self.a_b_m2 * xdot_m_s

    def clamp_to_stroke(self, x_m):
        return np.clip(x_m, self.x_min_m, self.x_max_m)


def actuator_force(p_a_pa, p_b_pa, a_a_m2: float, a_b_m2: float, p_atm_pa: float):
    """F_a [N] = Pa Aa - Pb Ab - Patm Ar (Eq. 3, ch. II; Eq. 11, ch. III)."""
    return p_a_pa * a_a_m2 - p_b_pa * a_b_m2 - p_atm_pa * (a_a_m2 - a_b_m2)  # Eq. (3), ch. II


def end_stop_force(x_m, xdot_m_s, x_min_m: float, x_max_m: float,
                   stiffness_n_m: float, damping_n_s_m: float):
    """Contact force [N] of the end stops, a stiff one-sided spring-damper.

    The paper does not model the end stops; this keeps a simulated piston inside
    the stroke without a discontinuous clamp.
    """
    x = np.asarray(x_m, dtype=float)
    v = np.asarray(xdot_m_s, dtype=float)
    below = np.minimum(x - x_min_m, 0.0)
    above = np.maximum(x - x_max_m, 0.0)
    pen = below + above
    force = -stiffness_n_m * pen - damping_n_s_m * v * (pen != 0.0)
    # a stop can push but never pull
    force = np.where(below < 0.0, np.maximum(force, 0.0), force)
    force = np.where(above > 0.0, np.minimum(force, 0.0), force)
    return force if force.ndim else float(force)
