"""How a chapter II report looks on the terminal (shared by `sim` and `analyze`)."""

from __future__ import annotations

from .common import fmt, table


def _listed(title: str, listed: int, count: int | None) -> str:
    """A table's title, saying so when it lists only the first of more (`sim`'s summary of a long run)."""
    return f"{title} (the first {listed} of {count})" if count is not None and count > listed else title


def print_chapter2(con, c2: dict) -> None:
    if "steps" in c2:
        t = table(_listed("Steps", len(c2["steps"]), c2.get("steps_count")),
                  ["t [s]", "plateau", "rise 10-90 % [ms]", "overshoot [%]", "settling 2 % [s]",
                   "steady-state error [mm]"])
        for s in c2["steps"]:
            t.add_row(fmt(s["t_step_s"], 4), s["plateau"], fmt(s["rise_time_s"] * 1e3, 4), fmt(s["overshoot_pct"], 3),
                      fmt(s["settling_time_s"], 3), fmt(s["steady_state_error_m"] * 1e3, 3))
        con.print(t)
    if "tracking" in c2:
        tr = c2["tracking"]
        con.print(f"  tracking after the first period ({tr['period_s']:g} s): max error {tr['max_error_m'] * 1e3:.3f} mm, "
                  f"RMS {tr['rms_error_m'] * 1e3:.3f} mm")
    if "force_tracking" in c2:
        fr = c2["force_tracking"]
        con.print(f"  force tracking at {fr['frequency_hz']:g} Hz: amplitude ratio {fr['amplitude_ratio']:.4f} "
                  f"({fr['amplitude_error_pct']:.2f} % error), phase lag {fr['phase_lag_deg']:.2f} deg")
    if "estimates" in c2:
        with_plant = any("plant_value" in e for e in c2["estimates"].values())
        t = table("Adaptive estimates", ["estimate", "final", "converged", "within 5 % from [s]",
                                         *(["plant", "final - plant"] if with_plant else [])])
        for name, e in c2["estimates"].items():
            state = {True: "yes", False: f"no, drifting {fmt(e['drift_per_s'], 3)}/s", None: "log too short"}[
                e.get("converged")]
            t.add_row(name, fmt(e["final_value"], 4), state,
                      fmt(e["time_to_band_s"], 3, missing="never" if e.get("converged") is not False else "-"),
                      *([fmt(e.get("plant_value"), 4), fmt(e.get("error_against_plant"), 3)] if with_plant else []))
        con.print(t)
    for pc in c2.get("payload_changes", []):
        t = table(f"Payload change at {pc['t_s']:g} s", ["estimate", "before", "after", "shift"])
        for name, s in pc["estimates"].items():
            t.add_row(name, fmt(s["before"], 4), fmt(s["after"], 4), fmt(s["shift"], 4))
        con.print(t)
    for note in c2.get("notes", []):
        con.print(f"  not reported: {note}")


def print_hopping(con, hop: dict | None) -> None:
    """Ch. IV: the steady hop (after the first three) and its spread, then each hop."""
    from ..analyze.hopping import apex_at_sensor_end_note

    if not hop:
        return
    if hop.get("note"):
        con.print(f"  hopping: {hop['note']}")
        return
    if "steady_t_hop_s" in hop:
        con.print(f"  hopping, {hop['steady_hops']} steady hops: T_hop {hop['steady_t_hop_s']:.3f} s "
                  f"(spread {hop['steady_t_hop_spread'] * 100:.1f} %), T_air {hop['steady_t_air_s']:.3f} s "
                  f"(spread {hop['steady_t_air_spread'] * 100:.1f} %), apex {hop['steady_apex_m'] * 1e3:.1f} mm, "
                  f"foot clearance {hop['steady_foot_clearance_m'] * 1e3:.1f} mm, bounces {hop['bounces']}")
        clipped = apex_at_sensor_end_note(hop)
        if clipped:
            con.print(f"  {clipped}")
        if hop.get("air_per_hop_g") is not None:
            energy = hop.get("air_energy_per_hop_j")
            con.print(f"  air per hop {hop['air_per_hop_g'] * 1e3:.1f} mg"
                      + (f" ({energy:.2f} J available)" if energy is not None else "")
                      + (f", {hop['valve_switchings_per_hop']:.0f} valve switchings per hop"
                         if hop.get("valve_switchings_per_hop") is not None else ""))
    t = table(_listed("Hops", len(hop["hops"]), hop.get("count")),
              ["lift-off [s]", "T_hop [s]", "T_air [s]", "apex [mm]", "foot clearance [mm]", "bounces", "air [mg]",
               "switchings"])
    for h in hop["hops"]:
        apex = fmt(h["apex_m"] * 1e3, 3)
        t.add_row(fmt(h["t_liftoff_s"], 4), fmt(h["t_hop_s"], 3), fmt(h["t_air_s"], 3),
                  f"≥ {apex}" if h.get("apex_at_sensor_end") else apex,
                  fmt(h["foot_clearance_m"] * 1e3, 3), str(h["bounces"]),
                  fmt(h["air_g"] * 1e3 if h["air_g"] is not None else None, 3),
                  str(h["valve_switchings"]) if h["valve_switchings"] is not None else "-")
    con.print(t)


def print_oscillation(con, osc: dict | None) -> None:
    """Ch. IV A1: the oscillator's steady amplitude and period (after the first three cycles)."""
    if not osc:
        return
    if "steady_period_s" not in osc:
        con.print(f"  oscillation: {osc['count']} cycles, too few for steady values")
        return
    line = (f"  oscillation, {osc['steady_cycles']} steady cycles: amplitude {osc['steady_amplitude_m'] * 1e3:.1f} mm "
            f"(spread {osc['steady_amplitude_spread'] * 100:.1f} %), period {osc['steady_period_s']:.3f} s "
            f"(spread {osc['steady_period_spread'] * 100:.1f} %)")
    if osc.get("air_per_cycle_g") is not None:
        line += f", air per cycle {osc['air_per_cycle_g'] * 1e3:.1f} mg"
    con.print(line)


def print_contact(con, c: dict | None) -> None:
    """Ch. III: each contact from the load cell, and the valve command's decay after the impact."""
    if not c:
        return
    t = table("Contacts (load cell)", ["contact [s]", "approach [m/s]", "peak [N]", "final [N]", "settling [s]",
                                       "bounces"])
    for k in c["contacts"]:
        t.add_row(fmt(k["t_contact_s"], 4), fmt(k["approach_velocity_m_s"], 3), fmt(k["peak_force_n"], 4),
                  fmt(k["final_force_n"], 4), fmt(k["settling_time_s"], 3, missing="never"), str(k["bounces"]))
    con.print(t)
    if "command_decay_time_s" in c:
        decay = c["command_decay_time_s"]
        con.print("  valve command after the impact: " + (f"its swing decayed to 10 % in {decay:.3f} s" if decay is not None
                                                          else "still swinging at the end of the log"))


def print_passivity(con, p: dict | None) -> None:
    """Ch. III Lemmas 1-3: the supply-rate integral and its bound."""
    if not p:
        return
    line = (f"  passivity: int -x_v F_a dt ends at {p['supply_integral_final']:.4g} V N s, minimum "
            f"{p['supply_integral_min']:.4g} at {p['t_min_s']:.3f} s")
    if "two_port_bound" in p:
        line += (f"; two-port supply (Eq. 41) minimum {p['two_port_integral_min']:.4g} against its bound "
                 f"{p['two_port_bound']:.4g}: {'above' if p['two_port_above_bound'] else 'BELOW'}")
    con.print(line)
    if p.get("note"):
        con.print(f"  ({p['note']})")


def print_pressure_tracking(con, p: dict | None) -> None:
    if not p:
        return
    for name, row in p.items():
        line = f"  chamber {name} pressure: rms error {row['rms_error_pa'] / 1e3:.2f} kPa" if row["rms_error_pa"] is not None \
            else f"  chamber {name} pressure:"
        if "amplitude_ratio" in row:
            line += (f", at {row['frequency_hz']:g} Hz amplitude ratio {row['amplitude_ratio']:.3f}, "
                     f"lag {row['phase_lag_deg']:.1f} deg")
        con.print(line)


def print_playback(con, p: dict | None) -> None:
    """Ch. II A3: the replay against the taught X position and Z force."""
    if not p:
        return
    ratio = p["z_force_rms_error_ratio"]
    con.print(f"  playback of {p.get('recording')}: X position rms error {p['x_rms_error_m'] * 1e3:.3f} mm "
              f"(max {p['x_max_error_m'] * 1e3:.2f} mm); Z force rms error {p['z_force_rms_error_n']:.3g} N, "
              + (f"{100 * ratio:.1f} % of the taught push's rms {p['z_force_taught_rms_n']:.3g} N "
                 f"beyond the slide's weight" if ratio is not None else "no taught force beyond the slide's weight"),
              markup=False)
    if p.get("recording_complete") is False:
        con.print("  (the recording was a damaged or unfinished log: what of it could be read was replayed)",
                  markup=False)
    if p.get("z_force"):
        con.print(f"  Z replays the {p['z_force']} (law {p.get('law')}): its rms error against that set-point "
                  f"{p['z_setpoint_rms_error_n']:.3g} N", markup=False)


def print_sections(con, rep: dict) -> None:
    """The sections of chapters III and IV beside chapter II's: hops, cycles, contacts, passivity, pressures."""
    print_hopping(con, rep.get("hopping"))
    print_oscillation(con, rep.get("oscillation"))
    print_contact(con, rep.get("contact"))
    print_passivity(con, rep.get("passivity"))
    print_pressure_tracking(con, rep.get("pressure_tracking"))
    print_playback(con, rep.get("playback"))
