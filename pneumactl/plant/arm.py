"""The 2-DOF pneumatic manipulator of ch. II A3 (Fig. 2-15): a horizontal X slide carrying a
vertical Z slide, each a double-acting cylinder on its own valve, the peg on the Z slide, and an
operator's hand on a handle that a load cell joins to the Z slide -- the teach-mode input.

Each axis is the cylinder of `plant.cylinder` (Eq. 3, 5 and 17, ch. II with the plant's
polytropic index and Karnopp friction): X (chambers a, b) moves the mass of both slides, Z
(chambers c, d, +z up against gravity) its own. The hand is a spring-damper from a point the
scenario moves along a path ([[hand_point]] tables, straight lines between them) to the tool:

    F_hand = k_h (p_hand(t) - p_tool) + b_h (p_hand'(t) - p_tool')     (x and z components)

X takes F_hand,x; the load cell measures F_hand,z, the force the operator pushes the handle with
along Z (`f_z_n`, + up), which the Z axis carries. A scenario's [work_surface] and [[hole]]
tables put a surface under the peg (`surface_force`); its push goes to the slides, not through
the load cell: the cell reads the operator's intent, which teach mode amplifies (ch. II A3). (A
cell under the peg would carry the surface's push too and read about 0 N while the operator
presses the peg onto the surface: nothing to amplify, nothing to record.)
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel, njit
from .base import (
    ADVANCE_SIG,
    LEAK_IN,
    N_AIR,
    P_ATM,
    POLY,
    R_GAS,
    TEMP,
    TRUTH_SIG,
    V_MIN,
    Plant,
    air_block,
    chamber_flow,
    hold_leaks,
    range_fault_from,
    rk4_stage,
    rk4_update,
    stop_force,
    supply_draw,
)
from .cylinder import (
    END_STOP_PENETRATION_M,
    STICK_VELOCITY_M_S,
    TINY_VELOCITY_M_S,
    holding_pressures,
    plant_polytropic_index,
    slide_acceleration,
)

X, XDOT, P_A, P_B, Z, ZDOT, P_C, P_D, M_SUPPLY = range(9)
N_STATE = 9
# per-axis parameter block (X first, then Z), after the air block
(MASS, G_AXIS, A_A, A_B, V_MID_A, V_MID_B, LO, HI, MODEL, F_V, F_CPOS, F_CNEG, F_STRIBECK, V_STRIBECK, V_STICK,
 STOP_K, STOP_B, N_AXIS) = range(18)
AX_X, AX_Z = N_AIR, N_AIR + N_AXIS
(HAND_K, HAND_B, F_EXTERNAL, SURF_ON, SURF_Z, SURF_K, SURF_B, N_HOLES, N_POINTS, PATH) = range(
    AX_Z + N_AXIS, AX_Z + N_AXIS + 10)  # the hand's path, then the holes (x_min, x_max, depth each), follow PATH
HOLE_MARGIN_M = 5e-3  # below the surface, the tool within this of a hole's edge is in that hole (against its wall)
TAU_STICK_S = 1e-3

TRUTH_FIELDS = ("t_s", "x_m", "xdot_m_s", "p_a_pa", "p_b_pa", "z_m", "zdot_m_s", "p_c_pa", "p_d_pa", "f_hand_x_n",
                "f_z_n", "m_supply_kg", "f_surface_x_n", "f_surface_z_n")


@njit(cache=True, fastmath=True)
def hand_point(p, t):
    """Where the hand is at t and how fast it moves: straight lines between the path's points."""
    n = int(p[N_POINTS])
    if n == 0:
        return 0.0, 0.0, 0.0, 0.0
    tp, xp, zp = PATH, PATH + n, PATH + 2 * n  # where the times, xs and zs start in p
    if t <= p[tp] or n == 1:
        return p[xp], p[zp], 0.0, 0.0
    if t >= p[tp + n - 1]:
        return p[xp + n - 1], p[zp + n - 1], 0.0, 0.0
    # i: the last point at or before t (np.searchsorted(times, t, "right") - 1), by bisection in p
    # itself: slices of p and searchsorted in every derivative took a tenth of the arm's time
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) >> 1
        if p[tp + mid] <= t:
            lo = mid + 1
        else:
            hi = mid
    i = lo - 1
    span = p[tp + i + 1] - p[tp + i]
    vx, vz = (p[xp + i + 1] - p[xp + i]) / span, (p[zp + i + 1] - p[zp + i]) / span
    return p[xp + i] + vx * (t - p[tp + i]), p[zp + i] + vz * (t - p[tp + i]), vx, vz


@njit(cache=True, fastmath=True)
def hand_force(t, x, z, xdot, zdot, p):
    if p[HAND_K] <= 0.0:
        return 0.0, 0.0
    hx, hz, hvx, hvz = hand_point(p, t)
    return p[HAND_K] * (hx - x) + p[HAND_B] * (hvx - xdot), p[HAND_K] * (hz - z) + p[HAND_B] * (hvz - zdot)


@njit(cache=True, fastmath=True)
def surface_force(x, z, xdot, zdot, p):
    """(F_x, F_z) of the work surface on the tool tip: a stiff spring-damper that only pushes, at
    the surface's height, or at a hole's bottom over a hole; below the surface inside a hole its
    walls hold the tool in x (the peg-in-hole task of Fig. 2-16)."""
    if p[SURF_ON] < 0.5:
        return 0.0, 0.0
    k, b, top = p[SURF_K], p[SURF_B], p[SURF_Z]
    level, fx = top, 0.0
    h0 = PATH + 3 * int(p[N_POINTS])
    for i in range(int(p[N_HOLES])):
        lo, hi, depth = p[h0 + 3 * i], p[h0 + 3 * i + 1], p[h0 + 3 * i + 2]
        if lo <= x <= hi:
            level = top - depth
        elif z < top and lo - HOLE_MARGIN_M < x < hi + HOLE_MARGIN_M:  # in the hole, pressed on its wall
            level = top - depth
            wall = lo if x < lo else hi
            fx = max(k * (wall - x) - b * xdot, 0.0) if x < lo else min(k * (wall - x) - b * xdot, 0.0)
    fz = max(k * (level - z) - b * zdot, 0.0) if z < level else 0.0
    return fx, fz


# (parameter block, position, velocity, chamber a, chamber b) of each axis, X then Z
AXES = ((AX_X, X, XDOT, P_A, P_B), (AX_Z, Z, ZDOT, P_C, P_D))


@njit(cache=True, fastmath=True)
def _derivatives(t, s, p, cin, out):
    """Each axis: Eq. (3), (5), (17), ch. II with its stops, friction and the hand's force."""
    fx, fz = hand_force(t, s[X], s[Z], s[XDOT], s[ZDOT], p)
    sx, sz = surface_force(s[X], s[Z], s[XDOT], s[ZDOT], p)
    fx, fz = fx + sx, fz + sz  # the slides carry the hand's force and the surface's (handle and peg have no mass of their own)
    supply = 0.0
    r_t = p[POLY] * p[R_GAS] * p[TEMP]
    for k, (o, ix, iv, ipa, ipb) in enumerate(AXES):
        x, v, pa, pb = s[ix], s[iv], s[ipa], s[ipb]
        mdot_a, mdot_b = chamber_flow(cin, 2 * k, pa, p), chamber_flow(cin, 2 * k + 1, pb, p)
        va = max(p[o + V_MID_A] + p[o + A_A] * x, p[V_MIN])
        vb = max(p[o + V_MID_B] - p[o + A_B] * x, p[V_MIN])
        f_a = pa * p[o + A_A] - pb * p[o + A_B] - p[P_ATM] * (p[o + A_A] - p[o + A_B])  # Eq. (3), ch. II
        f_ext = fx + p[F_EXTERNAL] if k == 0 else fz
        f = f_a + p[o + MASS] * p[o + G_AXIS] + f_ext + stop_force(x, v, p[o + LO], p[o + HI], p[o + STOP_K],
                                                                   p[o + STOP_B])
        out[ix] = v
        out[iv] = slide_acceleration(v, f, p[o + MASS], p[o + MODEL], p[o + F_V], p[o + F_CPOS], p[o + F_CNEG],
                                     p[o + F_STRIBECK], p[o + V_STRIBECK], p[o + V_STICK], TAU_STICK_S)
        supply += supply_draw(mdot_a, cin[2 * k, 0]) + supply_draw(mdot_b, cin[2 * k + 1, 0])
        out[ipa] = r_t / va * (mdot_a + cin[2 * k, LEAK_IN]) - p[POLY] * pa * p[o + A_A] * v / va  # Eq. (5), ch. II
        out[ipb] = r_t / vb * (mdot_b + cin[2 * k + 1, LEAK_IN]) + p[POLY] * pb * p[o + A_B] * v / vb
    out[M_SUPPLY] = supply


@kernel(ADVANCE_SIG, fastmath=True)
def advance(t, s, p, cin, dt, n_sub, scratch):
    """RK4 over dt in n_sub steps, valve openings held, the hand moving along its path."""
    h = dt / n_sub
    k1, k2, k3, k4, tmp = scratch[0], scratch[1], scratch[2], scratch[3], scratch[4]
    hold_leaks(cin, 0, 1, s[P_A], s[P_B], p)  # each axis's leaks, held over the step
    hold_leaks(cin, 2, 3, s[P_C], s[P_D], p)
    for i in range(n_sub):
        t0 = t + i * h
        _derivatives(t0, s, p, cin, k1)
        rk4_stage(s, k1, 0.5 * h, tmp)
        _derivatives(t0 + 0.5 * h, tmp, p, cin, k2)
        rk4_stage(s, k2, 0.5 * h, tmp)
        _derivatives(t0 + 0.5 * h, tmp, p, cin, k3)
        rk4_stage(s, k3, h, tmp)
        _derivatives(t0 + h, tmp, p, cin, k4)
        rk4_update(s, k1, k2, k3, k4, h)
        for j in (P_A, P_B, P_C, P_D):
            s[j] = max(s[j], 1.0)
        for j in (XDOT, ZDOT):
            if abs(s[j]) < TINY_VELOCITY_M_S:
                s[j] = 0.0


@kernel(TRUTH_SIG)
def truth(t, s, p, cin, out):
    out[0] = t
    out[1], out[2], out[3], out[4] = s[X], s[XDOT], s[P_A], s[P_B]
    out[5], out[6], out[7], out[8] = s[Z], s[ZDOT], s[P_C], s[P_D]
    hx, hz = hand_force(t, s[X], s[Z], s[XDOT], s[ZDOT], p)
    sx, sz = surface_force(s[X], s[Z], s[XDOT], s[ZDOT], p)
    out[9], out[10] = hx, hz  # the load cell between the handle and the Z slide: the operator's push
    out[11] = s[M_SUPPLY]
    out[12], out[13] = sx, sz


def _axis_block(p, o, *, mass, g, cyl, friction, stops, use_friction):
    p[o + MASS], p[o + G_AXIS] = mass, g
    p[o + A_A], p[o + A_B], p[o + V_MID_A], p[o + V_MID_B] = cyl.a_a_m2, cyl.a_b_m2, cyl.v_mid_a_m3, cyl.v_mid_b_m3
    p[o + LO], p[o + HI] = cyl.x_min_m, cyl.x_max_m
    model, f_v, f_cpos, f_cneg, f_s, v_s = friction
    p[o + MODEL], p[o + V_STRIBECK] = model, v_s
    if use_friction:
        p[o + F_V], p[o + F_CPOS], p[o + F_CNEG], p[o + F_STRIBECK] = f_v, f_cpos, f_cneg, f_s
        p[o + V_STICK] = STICK_VELOCITY_M_S
    p[o + STOP_K], p[o + STOP_B] = stops.stiffness_n_m, stops.damping_n_s_m


def _z_friction(rig) -> tuple:
    """Z's friction as the plant has it: [simulated_plant] axis_z_* (a Stribeck excess on the
    Coulomb level, Eq. 1) over [axis_z]'s, which are what the laws know."""
    z, sp = rig.axis_z, rig.simulated_plant
    viscous = z.viscous_n_s_m if sp.axis_z_viscous_n_s_m is None else sp.axis_z_viscous_n_s_m
    coulomb = z.coulomb_n if sp.axis_z_coulomb_n is None else sp.axis_z_coulomb_n
    if sp.axis_z_stribeck_n:
        return (1.0, viscous, coulomb, coulomb, sp.axis_z_stribeck_n, sp.axis_z_stribeck_velocity_m_s)
    return (0.0, viscous, coulomb, coulomb, 0.0, 1.0)


def build(rig, substeps: int, options: dict) -> Plant:
    """Both slides at rest holding themselves (Z against gravity), at options x0_m / z0_m; the
    hand (options["hand"] = (k, b, ((t, x, z), ...))) pulls from the first point of its path."""
    from ..errors import UsageError

    if rig.axis_z is None:
        raise UsageError(f"rig {rig.name}: the arm plant needs an [axis_z] section")
    z_axis = rig.axis_z
    use = options.get("friction", True) and rig.plant_friction.model != "none"
    n_hand = len(options["hand"][2]) if options.get("hand") else 0
    surface = options.get("surface")  # (z, stiffness, damping, ((x_min, x_max, depth), ...)) or None
    holes = surface[3] if surface else ()
    p = np.zeros(PATH + 3 * n_hand + 3 * len(holes))
    p[:N_AIR] = air_block(rig, plant_polytropic_index(rig, options))
    fr = rig.plant_friction  # the plant's own ([simulated_plant]), not the one teach cancels
    model = {"stribeck": 1.0, "stribeck-asymmetric": 2.0}.get(fr.model, 0.0)
    v_s = fr.stribeck_velocity_m_s if math.isfinite(fr.stribeck_velocity_m_s) else 1.0
    x_mass = rig.load.total_mass_kg + z_axis.moving_mass_kg  # X carries the Z slide
    _axis_block(p, AX_X, mass=x_mass, g=0.0, cyl=rig.cylinder, stops=rig.end_stops, use_friction=use,
                friction=(model, fr.viscous_n_s_m, fr.coulomb_n if model == 1 else fr.coulomb_pos_n,
                          fr.coulomb_n if model == 1 else fr.coulomb_neg_n, fr.stribeck_n, v_s))
    g_z = -rig.gravity_m_s2 if rig.gravity_m_s2 else -9.81  # Z is vertical, +z up, whatever X is
    _axis_block(p, AX_Z, mass=z_axis.moving_mass_kg, g=g_z, cyl=z_axis.cylinder, stops=rig.end_stops,
                use_friction=use, friction=_z_friction(rig))
    if n_hand:
        k_h, b_h, points = options["hand"]
        p[HAND_K], p[HAND_B], p[N_POINTS] = k_h, b_h, n_hand
        pts = np.array(points, dtype=float)
        p[PATH:PATH + n_hand], p[PATH + n_hand:PATH + 2 * n_hand] = pts[:, 0], pts[:, 1]
        p[PATH + 2 * n_hand:PATH + 3 * n_hand] = pts[:, 2]
    if surface:
        p[SURF_ON], p[SURF_Z], p[SURF_K], p[SURF_B], p[N_HOLES] = 1.0, surface[0], surface[1], surface[2], len(holes)
        h0 = PATH + 3 * n_hand
        for i, hole in enumerate(holes):
            p[h0 + 3 * i:h0 + 3 * i + 3] = hole
    x0, z0 = float(options.get("x0_m", 0.0)), float(options.get("z0_m", 0.0))
    s = np.zeros(N_STATE)
    s[X], s[Z] = x0, z0
    s[P_A], s[P_B] = holding_pressures(rig, x_mass, 0.0, x0)
    zc = z_axis.cylinder
    p_d = 0.5 * (rig.air.p_supply_pa + rig.air.p_atm_pa)
    s[P_D] = p_d  # Z holds its own weight: P_c A_c = P_d A_d + P_atm A_r + m g (Eq. 3, ch. II)
    s[P_C] = (p_d * zc.a_b_m2 + rig.air.p_atm_pa * zc.a_r_m2 + z_axis.moving_mass_kg * (-g_z)) / zc.a_a_m2
    half_x = rig.cylinder.stroke_m / 2 + END_STOP_PENETRATION_M
    half_z = zc.stroke_m / 2 + END_STOP_PENETRATION_M
    pressure = lambda v: f"a chamber pressure fell to {v:.3g} Pa (absolute)"  # noqa: E731
    checks = [("x_m", -half_x, half_x, lambda v: f"x = {v * 1e3:.1f} mm, beyond the X stroke and its end stops"),
              ("z_m", -half_z, half_z, lambda v: f"z = {v * 1e3:.1f} mm, beyond the Z stroke and its end stops")]
    checks += [(f, 0.0, math.inf, pressure) for f in ("p_a_pa", "p_b_pa", "p_c_pa", "p_d_pa")]
    return Plant("arm", s, p, advance, truth, TRUTH_FIELDS, ("a", "b", "c", "d"), int(substeps),
                 params={"polytropic_index": p[POLY], "x_mass_kg": x_mass, "z_mass_kg": z_axis.moving_mass_kg},
                 force_index=F_EXTERNAL, range_check=range_fault_from(TRUTH_FIELDS, checks))
