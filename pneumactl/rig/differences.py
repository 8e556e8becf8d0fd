"""How a rig's simulated plant differs from what its laws are told, and the recipe overrides
that undo each difference alone.

The laws read [friction], [ground], [axis_z], `rig.polytropic_index` and the valve recipes (the
paper's models); the simulated plant reads [simulated_plant] over them. `rigs show --json`,
`paper check` (its ablations: "which difference alone explains a miss") and the tests read this,
so a rig whose plant is its controller's model is visible in one place.
"""

from __future__ import annotations

from pathlib import Path


def _friction_text(fr) -> str:
    if fr.model == "none":
        return "none"
    text = f"viscous {fr.viscous_n_s_m:g} N s/m"
    if fr.model == "stribeck":
        text += f", Coulomb {fr.coulomb_n:g} N"
    else:
        text += f", Coulomb {fr.coulomb_pos_n:g} / {fr.coulomb_neg_n:g} N"
    if fr.stribeck_n:
        text += f", Stribeck excess {fr.stribeck_n:g} N at {fr.stribeck_velocity_m_s * 1e3:g} mm/s (Eq. 1, ch. II)"
    return text


def _zero(rig, base: str) -> str:
    """The override setting [simulated_plant] ``base`` to zero, in the unit it was written with
    (an override in another unit would be the same key given twice)."""
    key = next((e.written for e in rig.entries if e.key == f"simulated_plant.{base}"), None)
    return f"simulated_plant.{key}=0" if key else f"simulated_plant.{base}=0"


def plant_differences(rig) -> list[dict]:
    """Each way the plant is not the laws' model: {"what", "plant", "law", "undo"} with ``undo``
    the rig overrides that make that one aspect the law's again."""
    sp, out = rig.simulated_plant, []
    fr, law_fr = rig.plant_friction, rig.friction
    if sp.friction is not None and sp.friction != law_fr:
        out.append({"what": "friction", "plant": _friction_text(fr), "law": _friction_text(law_fr),
                    "undo": ['simulated_plant.friction_model="law"']})
    elif fr.stribeck_n:  # the plant's friction is [friction] itself, which the laws estimate (MRAC)
        out.append({"what": "friction", "plant": _friction_text(fr),
                    "law": "Eq. (2), ch. II: viscous and two Coulomb levels, estimated online, no Stribeck term",
                    "undo": ["friction.stribeck_n=0"]})
    z = rig.axis_z
    if z is not None and (sp.axis_z_viscous_n_s_m not in (None, z.viscous_n_s_m)
                          or sp.axis_z_coulomb_n not in (None, z.coulomb_n) or sp.axis_z_stribeck_n):
        out.append({"what": "axis_z friction",
                    "plant": (f"viscous {sp.axis_z_viscous_n_s_m or z.viscous_n_s_m:g} N s/m, Coulomb "
                              f"{z.coulomb_n if sp.axis_z_coulomb_n is None else sp.axis_z_coulomb_n:g} N, Stribeck "
                              f"excess {sp.axis_z_stribeck_n:g} N"),
                    "law": f"viscous {z.viscous_n_s_m:g} N s/m, Coulomb {z.coulomb_n:g} N",
                    "undo": [f"simulated_plant.axis_z_viscous_n_s_m={z.viscous_n_s_m!r}",
                             f"simulated_plant.axis_z_coulomb_n={z.coulomb_n!r}", "simulated_plant.axis_z_stribeck_n=0"]})
    n_law = rig.air.polytropic_index
    if sp.polytropic_index is not None and sp.polytropic_index != n_law:
        out.append({"what": "air", "plant": f"polytropic index {sp.polytropic_index:g}",
                    "law": f"polytropic index {n_law:g} ({'isothermal' if n_law == 1.0 else 'adiabatic'})",
                    "undo": [f"simulated_plant.polytropic_index={n_law!r}"]})
    if sp.valve_characteristic:
        out.append({"what": "valve", "plant": f"the measured flow {Path(sp.valve_characteristic).name}",
                    "law": "the catalogue model (C_f from the nominal flow, Eq. 36, ch. II; the ideal port geometry)",
                    "undo": ['simulated_plant.valve_characteristic="catalogue"']})
    solenoids = [vb for vb in rig.valves if vb.is_solenoid]
    if solenoids:
        v = solenoids[0].valve
        out.append({"what": "valve",
                    "plant": (f"ISO 6358 flow (C {v.sonic_conductance_m3_s_pa * 1e8:g} l/(s bar), b {v.critical_ratio:g})"
                              f" after a {v.switching_time_s * 1e3:g} ms switching delay"),
                    "law": "an instant switch; the law models no flow (ch. IV §6)", "undo": []})
    taus = [getattr(vb.valve, "spool_time_constant_s", 0.0) for vb in rig.valves if not vb.is_solenoid]
    tau = sp.spool_time_constant_s if sp.spool_time_constant_s is not None else max(taus, default=0.0)
    if taus and tau > 0.0:
        out.append({"what": "spool", "plant": f"a {tau * 1e3:g} ms first-order spool lag",
                    "law": "an ideal spool (ch. II A1, ch. IV §4: valve dynamics neglected)",
                    "undo": ["simulated_plant.spool_time_constant_ms=0"]})
    if sp.leaks:
        out.append({"what": "leakage",
                    "plant": (f"sonic conductances a to atmosphere {sp.leak_a_m3_s_pa * 1e8:g}, b to atmosphere "
                              f"{sp.leak_b_m3_s_pa * 1e8:g}, across the piston {sp.leak_across_piston_m3_s_pa * 1e8:g} "
                              "l/(s bar)"),
                    "law": "tight chambers",
                    "undo": ["simulated_plant.leak_a_l_s_bar=0", "simulated_plant.leak_b_l_s_bar=0",
                             "simulated_plant.leak_across_piston_l_s_bar=0"]})
    c, pc = rig.cylinder, rig.plant_cylinder
    if pc != c:
        out.append({"what": "volume",
                    "plant": f"dead volumes {pc.dead_volume_a_m3 * 1e6:g} / {pc.dead_volume_b_m3 * 1e6:g} cm3",
                    "law": f"dead volumes {c.dead_volume_a_m3 * 1e6:g} / {c.dead_volume_b_m3 * 1e6:g} cm3",
                    "undo": [f"simulated_plant.dead_volume_a_cm3={c.dead_volume_a_m3 * 1e6!r}",
                             f"simulated_plant.dead_volume_b_cm3={c.dead_volume_b_m3 * 1e6!r}"]})
    if sp.valve_flow_scale != 1.0:
        out.append({"what": "valve flow", "plant": f"every valve's flow x {sp.valve_flow_scale:g}",
                    "law": "the valve recipes' flow", "undo": ["simulated_plant.valve_flow_scale=1.0"]})
    if sp.valve_null_offset_v and any(not vb.is_solenoid for vb in rig.valves):
        out.append({"what": "valve null", "plant": f"each spool centred at the null {sp.valve_null_offset_v * 1e3:+g} mV",
                    "law": "a spool centred at the valve recipe's null voltage",
                    "undo": [_zero(rig, "valve_null_offset")]})
    if any(v for _, v in sp.sensor_offsets):
        units = {"x": (1e3, "mm"), "y": (1e3, "mm"), "p_a": (1e-3, "kPa"), "p_b": (1e-3, "kPa")}
        out.append({"what": "sensor offsets",
                    "plant": ", ".join(f"{m} reads {v * units[m][0]:+g} {units[m][1]}" for m, v in sp.sensor_offsets if v),
                    "law": "sensors as their recipes calibrate them",
                    "undo": [_zero(rig, f"sensor_offset_{m}") for m, v in sp.sensor_offsets if v]})
    if rig.plant_mass_kg != rig.load.total_mass_kg:
        out.append({"what": "mass", "plant": f"moving mass {rig.plant_mass_kg:g} kg",
                    "law": f"moving mass {rig.load.total_mass_kg:g} kg",
                    "undo": [f"simulated_plant.payload_mass_kg={rig.load.payload_mass_kg!r}"]})
    g, pg = rig.ground, rig.plant_ground
    if g is not None and pg != g:
        out.append({"what": "ground", "plant": f"k {pg.stiffness_n_m:g} N/m, b {pg.damping_n_s_m:g} N s/m",
                    "law": f"k {g.stiffness_n_m:g} N/m, b {g.damping_n_s_m:g} N s/m (Eq. 62, ch. IV)",
                    "undo": [f"simulated_plant.ground_stiffness_n_m={g.stiffness_n_m!r}",
                             f"simulated_plant.ground_damping_n_s_m={g.damping_n_s_m!r}"]})
    return out


def ablations(rig) -> dict[str, list[str]]:
    """Name -> overrides undoing one difference of the plant from the laws' model."""
    names = {"friction": "the law's friction", "axis_z friction": "the law's Z friction", "air": "the law's air",
             "valve": "catalogue valve", "spool": "ideal spool", "leakage": "no leakage", "ground": "the law's ground",
             "volume": "the law's dead volumes", "valve flow": "the law's valve flow", "mass": "the law's mass",
             "valve null": "the law's valve null", "sensor offsets": "calibrated sensors"}
    out = {}
    for d in plant_differences(rig):
        if d["undo"]:
            name = "no Stribeck friction" if d["undo"] == ["friction.stribeck_n=0"] else names[d["what"]]
            out[name] = d["undo"]
    return out


def law_model_overrides(rig) -> list[str]:
    """Overrides that make the simulated plant the laws' model in every respect a recipe can
    undo (tests of the law on its own model; a solenoid's flow has no law counterpart)."""
    return [o for d in plant_differences(rig) for o in d["undo"]]
