"""`pneumactl analyze`: a report from a run log — what every log has, then the sections
that apply to it.

Sections are functions (channels, log) -> dict or None, listed in `SECTIONS`: the
chapter III and IV reports (contact force, hop period, air per cycle) are added
there without touching the rest.
"""

from __future__ import annotations

import json
import math
from typing import Callable

import numpy as np

from ..log import schemas
from ..log.reader import RunLog
from .report import Channels, chapter2_report, friction_truth
from .valves import COMMAND_PATTERNS, valve_roles


def payload_change_times(log: RunLog) -> list[float]:
    """[[event]] times of the attached scenario recipe (payload changes)."""
    text = log.attachments.get("scenario.toml")
    if not text:
        return []
    try:
        import tomlkit

        doc = tomlkit.parse(text.decode())
    except Exception:
        return []
    times = []
    for ev in doc.get("event", []) or []:
        for key, value in ev.items():
            if key.startswith("t_") and isinstance(value, (int, float)):
                from ..units import to_si

                try:
                    times.append(to_si(float(value), key[2:]))
                except KeyError:
                    pass
    return sorted(times)


# the fields the sections read: `analyze` decodes only these (plus t_s)
NEEDED_COLUMNS = {
    schemas.STATE_TOPIC: ("t_s", "x_m", "f_a_n", "y_m", "p_a_pa", "p_b_pa"),
    schemas.REFERENCE_TOPIC: ("t_s", "x_d_m", "f_d_n", "p_ad_pa", "p_bd_pa"),
    schemas.ESTIMATE_TOPIC: ("t_s", "f_v_hat_n_s_m", "f_cpos_hat_n", "f_cneg_hat_n"),
    schemas.COMMAND_TOPIC: ("t_s", "x_v_v", *COMMAND_PATTERNS),
    schemas.TRUTH_TOPIC: ("t_s", "m_supply_kg"),
}
NEEDED_COLUMNS[schemas.STATE_TOPIC] += ("f_ext_n",)  # the contact report
NEEDED_COLUMNS[schemas.REFERENCE_TOPIC] += ("f_dz_n", "f_push_taught_n")  # the playback report
NEEDED_COLUMNS[schemas.ESTIMATE_TOPIC] += ("f_az_n",)


def report_columns(reference_quantity: str | None, load_cell: bool = False,
                   tracks_pressures: bool = False) -> dict[str, tuple[str, ...]]:
    """The columns the report of a run whose controller tracks this quantity reads: a position
    loop's report never looks at forces, a force loop's never at positions or estimates (what
    keeps reading back an hour-long run small); on a rig with a load cell (`load_cell`) the
    contact report's too, and for inner pressure loops (`tracks_pressures`, impedance) the
    pressure-tracking report's. tests/test_analyze.py checks, on every sample log, that these
    give the report that `NEEDED_COLUMNS` gives."""
    pressures = {schemas.STATE_TOPIC: ("t_s", "p_a_pa", "p_b_pa"), schemas.REFERENCE_TOPIC: ("t_s", "p_ad_pa", "p_bd_pa")}
    if reference_quantity == "position":  # one t_s for all: every channel shares the control grid
        cols = {schemas.STATE_TOPIC: ("x_m", *(("t_s", "f_ext_n") if load_cell else ())),
                schemas.REFERENCE_TOPIC: ("t_s", "x_d_m"),
                schemas.ESTIMATE_TOPIC: NEEDED_COLUMNS[schemas.ESTIMATE_TOPIC][1:],
                **({schemas.COMMAND_TOPIC: ("t_s",)} if load_cell else {})}
        if tracks_pressures:
            cols = {t: tuple(dict.fromkeys(cols.get(t, ()) + pressures.get(t, ()))) for t in {*cols, *pressures}}
        return cols
    if reference_quantity == "pressure":  # the pressure loops' report
        return pressures
    if reference_quantity == "force":
        return {schemas.STATE_TOPIC: ("f_a_n",), schemas.REFERENCE_TOPIC: ("t_s", "f_d_n")}
    if reference_quantity is None:  # open loop, hopping: the hop report reads the housing and the foot
        return {schemas.STATE_TOPIC: ("t_s", "x_m", "y_m", "f_ext_n", "f_a_n"),
                schemas.REFERENCE_TOPIC: ("t_s", "x_d_m", "f_d_n",  # a contact's force loop (sigmoid-contact)
                                          "f_dz_n", "f_push_taught_n"),  # playback
                schemas.ESTIMATE_TOPIC: NEEDED_COLUMNS[schemas.ESTIMATE_TOPIC][1:],  # playback's MRAC on X
                schemas.COMMAND_TOPIC: ("t_s", "x_v_v", *COMMAND_PATTERNS),
                schemas.TRUTH_TOPIC: ("t_s", "m_supply_kg")}
    return NEEDED_COLUMNS


# what the hop, oscillation, contact and passivity reports read of a run without a tracked quantity on
# a hopper or an oscillator (an hour of a hopper's log analysed in 2.1 s, not 2.8 s, medians of 3, without the set-points
# and estimates)
HOPPING_PLANTS = ("hopper", "oscillator")
HOPPING_COLUMNS = {schemas.STATE_TOPIC: ("t_s", "x_m", "y_m", "f_ext_n", "f_a_n"),
                   schemas.COMMAND_TOPIC: ("t_s", "x_v_v", *COMMAND_PATTERNS),
                   schemas.TRUTH_TOPIC: ("t_s", "m_supply_kg")}


# (reference_quantity, tracks_pressures) of the shipped controllers' specs, so that `analyze`
# need not import the control laws (and numba) to choose its columns; tests/test_analyze.py
# checks it against the registry
SHIPPED_REPORT_KINDS = {
    "mrac": ("position", False), "impedance": ("position", True), "force-smc": ("force", False),
    "pressure-smc": ("pressure", False), **{name: (None, False) for name in (
        "teach", "playback", "open-loop", "hop-energetic", "hop-solenoid", "hop-raibert", "oscillator",
        "sigmoid-contact", "passive-force")},
}


def columns_for_run(run_metadata: dict | None) -> dict[str, tuple[str, ...]]:
    """The report's columns for a log whose run metadata (`pneumactl.run`) names a shipped
    controller and its rig; `NEEDED_COLUMNS` when it does not (a foreign or damaged log, a
    plug-in controller)."""
    run = run_metadata or {}
    if run.get("controller") not in SHIPPED_REPORT_KINDS:
        return NEEDED_COLUMNS
    rig = _parameters(run).get("rig", {})
    if not isinstance(rig, dict):
        return NEEDED_COLUMNS
    quantity, tracks_pressures = SHIPPED_REPORT_KINDS[run["controller"]]
    load_cell = any(k.startswith("sensors.") and k.endswith(".measures") and v == "f_ext" for k, v in rig.items())
    cols = report_columns(quantity, load_cell, tracks_pressures)
    if quantity is None and rig.get("rig.plant") in HOPPING_PLANTS:
        cols = HOPPING_COLUMNS  # (none of the hop and oscillation laws has a report of its set-points or estimates)
    # each channel's own time base too (8 bytes a sample): in a log that lost a chunk, channels no
    # longer share one grid, and a log cut before its first reference message still has its samples
    return {topic: tuple(dict.fromkeys(("t_s", *fields))) for topic, fields in cols.items()}


def _chapter2(ch: Channels, log: RunLog) -> dict | None:
    rep = chapter2_report(ch, payload_change_times(log), plant_truth(log),
                          position_shape=_controller(log).get("controller") != "playback")
    return rep or None


def _controller(log: RunLog) -> dict:
    c = _run_parameters(log).get("controller", {})
    return c if isinstance(c, dict) else {}


def plant_truth(log: RunLog) -> dict[str, float] | None:
    """The simulated plant's friction, from the run's parameters, when the run was simulated
    (offline or through the sim driver); None for a real rig, whose truth nobody logged."""
    run = log.metadata.get(schemas.RUN_METADATA, {})
    if run.get("driver") != "sim":
        return None
    try:
        rig = json.loads(run.get("parameters", "{}")).get("rig", {})
    except (TypeError, ValueError, AttributeError):
        return None
    if not isinstance(rig, dict) or "friction.model" not in rig:
        return None
    try:
        return friction_truth(rig["friction.model"], *(float(rig.get(f"friction.{k}", 0.0)) for k in
                                                       ("viscous", "coulomb_pos", "coulomb_neg", "coulomb")))
    except (TypeError, ValueError):
        return None


def _hopping(ch: Channels, log: RunLog) -> dict | None:
    """Ch. IV: hops from the foot sensor (a rig without one, or a foot that never left the ground, has none)."""
    from .hopping import hopping_report

    st = schemas.STATE_TOPIC
    if not (ch.has(st, "y_m") and ch.has(st, "x_m") and ch.has(st, "t_s")):
        return None
    y = ch.col(st, "y_m")
    if len(y) < 3 or not np.any(y != 0.0):
        return None
    cmd = schemas.COMMAND_TOPIC
    switches = {v.field: ch.col(cmd, v.field) for v in valve_roles(log) if v.solenoid and ch.has(cmd, v.field)}
    if switches and len(next(iter(switches.values()))) != len(y):
        switches = {}  # (a command channel that lost messages is not on the state's grid)
    out = hopping_report(ch.col(st, "t_s"), ch.col(st, "x_m"), y, **_supply(ch), switch_signals=switches or None,
                         air=_air(log))
    if out is None and _controller_name(log).startswith("hop-"):
        # a hopping law whose foot never left the ground: say so rather than leave the section out
        return dict(NO_HOP, hops=[])
    return out


def _supply(ch: Channels) -> dict:
    """The plant truth's supply mass (a simulated run), for the air per hop or cycle."""
    tr = schemas.TRUTH_TOPIC
    if ch.has(tr, "m_supply_kg") and ch.has(tr, "t_s"):
        return {"t_truth": ch.col(tr, "t_s"), "m_supply": ch.col(tr, "m_supply_kg")}
    return {}


def _air(log: RunLog) -> dict | None:
    """The rig's air constants (air.* of the run's parameters), SI."""
    rig = _run_parameters(log).get("rig", {})
    if not isinstance(rig, dict):
        return None
    return {k[4:]: v for k, v in rig.items() if k.startswith("air.")} or None


def _rig_plant(log: RunLog) -> str | None:
    rig = _run_parameters(log).get("rig", {})
    return rig.get("rig.plant") if isinstance(rig, dict) else None


def _oscillation(ch: Channels, log: RunLog) -> dict | None:
    """Ch. IV A1: the horizontal oscillator's cycles (a run on an oscillator rig)."""
    from .hopping import oscillation_report

    st = schemas.STATE_TOPIC
    if _rig_plant(log) != "oscillator" or not (ch.has(st, "x_m") and ch.has(st, "t_s")):
        return None
    return oscillation_report(ch.col(st, "t_s"), ch.col(st, "x_m"), **_supply(ch), air=_air(log))


def _run_parameters(log: RunLog) -> dict:
    return _parameters(log.metadata.get(schemas.RUN_METADATA, {}))


def _parameters(run_metadata: dict) -> dict:
    """The run metadata's `parameters` JSON ({} when absent or unreadable)."""
    try:
        p = json.loads(run_metadata.get("parameters", "{}"))
    except (TypeError, ValueError, AttributeError):
        return {}
    return p if isinstance(p, dict) else {}


def _spool_offset(ch: Channels, log: RunLog) -> np.ndarray | None:
    """x_v: the passive-force law's own, or an open-loop 4-way valve's command less its closed voltage."""
    source = spool_offset_source({t: f for t, (f, _) in ch.data.items()}, log)
    if source is None:
        return None
    field, closed = source
    column = ch.col(schemas.COMMAND_TOPIC, field)
    return column if closed is None else column - closed


def spool_offset_source(fields: dict[str, tuple[str, ...]], log: RunLog) -> tuple[str, float | None] | None:
    """Where x_v comes from, given the topics' fields: (command field, the closed voltage to take
    off it, or None for the law's own x_v_v), or None."""
    cmd = fields.get(schemas.COMMAND_TOPIC, ())
    if "x_v_v" in cmd:
        return "x_v_v", None
    valves = valve_roles(log)
    if len(valves) == 1 and valves[0].connection == "4-way" and not valves[0].solenoid and valves[0].field in cmd:
        return valves[0].field, valves[0].safe_voltage_v if valves[0].safe_voltage_v is not None else 5.0
    return None


def _contact(ch: Channels, log: RunLog) -> dict | None:
    """Ch. III: contacts from the load cell (a rig without one has none)."""
    from .contact import contact_report

    st, cmd = schemas.STATE_TOPIC, schemas.COMMAND_TOPIC
    if not (ch.has(st, "f_ext_n") and ch.has(st, "t_s")):
        return None
    t = ch.col(st, "t_s")
    x_v = _spool_offset(ch, log)
    t_cmd = ch.col(cmd, "t_s") if ch.has(cmd, "t_s") else t
    return contact_report(t, ch.col(st, "f_ext_n"), ch.col(st, "x_m") if ch.has(st, "x_m") else None,
                          t_cmd[:len(x_v)] if x_v is not None else None, x_v)


def _passivity(ch: Channels, log: RunLog) -> dict | None:
    """Ch. III Lemmas 1-3: the supply-rate integral of a 4-way valve run (passive-force, or an
    open-loop valve for the contrast of Lemma 2)."""
    from .contact import passivity_report

    st = schemas.STATE_TOPIC
    params = _run_parameters(log)
    controller = params.get("controller", {}) if isinstance(params.get("controller"), dict) else {}
    if controller.get("controller") not in ("passive-force", "open-loop") or not ch.has(st, "f_a_n"):
        return None
    x_v = _spool_offset(ch, log)
    if x_v is None:
        return None
    t, f_a = ch.col(st, "t_s"), ch.col(st, "f_a_n")
    n = min(len(t), len(f_a), len(x_v))
    if n < 3:
        return None
    if controller.get("controller") == "passive-force":
        f_d = float(controller.get("f_d_n", 0.0)) + float(controller.get("coulomb_compensation_n", 0.0))
        return passivity_report(t[:n], x_v[:n], f_a[:n], k0=float(controller["k0"]),
                                k1=float(controller["k1_n_s_v"]), f_d=f_d)
    return passivity_report(t[:n], x_v[:n], f_a[:n])


def _pressure_tracking(ch: Channels, log: RunLog) -> dict | None:
    """Ch. III A1: each chamber's pressure against its set-point (the pressure loops' runs)."""
    from .contact import pressure_tracking_report

    st, ref = schemas.STATE_TOPIC, schemas.REFERENCE_TOPIC
    pairs = {c: (ch.col(ref, f"p_{c}d_pa"), ch.col(st, f"p_{c}_pa")) for c in ("a", "b")
             if ch.has(ref, f"p_{c}d_pa") and ch.has(st, f"p_{c}_pa")}
    if not pairs or not ch.has(ref, "t_s") or "p_bd_pa" not in (ch.data.get(ref, ((),))[0]):
        return None  # (the energetic hoppers log a P_ad of chamber a only: theirs is the hop report)
    controller = _run_parameters(log).get("controller", {})
    periodic = isinstance(controller, dict) and controller.get("controller") == "pressure-smc"
    return pressure_tracking_report(ch.col(ref, "t_s"), pairs, periodic=periodic)


def _playback(ch: Channels, log: RunLog) -> dict | None:
    """Ch. II A3: the replay against the taught X position and Z force it logged as its set-points."""
    from .playback import playback_report

    st, ref, est = schemas.STATE_TOPIC, schemas.REFERENCE_TOPIC, schemas.ESTIMATE_TOPIC
    controller = _controller(log)
    if controller.get("controller") != "playback" or not all(
            ch.has(*c) for c in ((st, "x_m"), (ref, "t_s"), (ref, "x_d_m"), (ref, "f_dz_n"), (ref, "f_push_taught_n"),
                                 (est, "f_az_n"))):
        return None
    rep = playback_report(ch.col(ref, "t_s"), ch.col(st, "x_m"), ch.col(ref, "x_d_m"), ch.col(est, "f_az_n"),
                          ch.col(ref, "f_push_taught_n"), ch.col(ref, "f_dz_n"), float(controller.get("z_weight_n", 0.0)))
    if rep:
        rep.update(recording=controller.get("recording"), recording_complete=controller.get("recording_complete"),
                   law=controller.get("law"), z_force=controller.get("z_force"))
    return rep


SECTIONS: list[tuple[str, Callable[[Channels, RunLog], dict | None]]] = [
    ("chapter2", _chapter2),
    ("hopping", _hopping),
    ("oscillation", _oscillation),
    ("contact", _contact),
    ("passivity", _passivity),
    ("pressure_tracking", _pressure_tracking),
    ("playback", _playback),
]


def general(log: RunLog, times: tuple[int, float, float, float] | None = None) -> dict:
    """What every log has. ``times``: (samples, first t, last t, median step) of the state's time
    column when the log was streamed (`stream.GeneralStream`): its rows are then not in ``log``."""
    run = log.metadata.get(schemas.RUN_METADATA, {})
    end = log.metadata.get(schemas.RUN_END_METADATA)
    if times is None:
        state = log.channels.get(schemas.STATE_TOPIC)
        if state is not None and "t_s" not in state.fields:  # (a report that read only the reference's t_s)
            state = log.channels.get(schemas.REFERENCE_TOPIC)
        t = state.rows[:, state.fields.index("t_s")] if state is not None and len(state.rows) else np.zeros(0)
        dt = float(np.median(np.diff(t))) if len(t) > 2 else math.nan
        n = len(t)
        duration = float(t[-1] - t[0] + (dt if math.isfinite(dt) else 0.0)) if n else 0.0
    else:
        n, first, last, dt = times
        duration = float(last - first + (dt if math.isfinite(dt) else 0.0)) if n else 0.0
    expected = _float(run.get("duration_s"))
    out = {
        "file": log.path,
        "controller": run.get("controller"), "rig": run.get("rig"), "scenario": run.get("scenario"),
        "driver": run.get("driver"), "start_time": run.get("start_time"),
        "control_rate_hz": _float(run.get("control_rate_hz")),
        "duration_s": duration, "samples": int(n),
        "late_cycles": _int(end.get("late_cycles")) if end else None,
        "exit_status": end.get("exit_status") if end else None,
        "reason": end.get("reason") if end else "no pneumactl.run_end record: the run did not finish",
        "complete": log.complete and end is not None and not log.issues and _finished(end),
        "issues": [i.to_json() for i in log.issues],
        "chunks_read": log.chunks_read, "chunks_lost": log.chunks_lost, "messages_lost": log.messages_lost,
        "unreadable_bytes": log.file_bytes - log.readable_bytes if not log.complete else 0,
        "events": [_event(e, log) for e in log.events],
        "channels": {topic: {"fields": list(c.all_fields), "samples": int(c.count), "fast_path": c.fast}
                     for topic, c in log.channels.items()},
    }
    recovered = log.metadata.get("pneumactl.recovered")
    if recovered is not None and str(recovered.get("lossless", "false")).lower() != "true":
        # a `log recover` copy: complete as a file, but the run it holds lost data
        out["complete"] = False
        out["recovered_from"] = recovered.get("source")
        out["issues"].append({"kind": "recovered", "message": "recovered from a damaged log: "
                              + "; ".join(i.get("message", "") for i in _json_list(recovered.get("issues")))})
    samples_end = _int(end.get("samples")) if end else None
    if samples_end is not None and samples_end > n:
        out["samples_missing"] = samples_end - int(n)
    if expected is not None and duration < expected - 1.5 * (dt if math.isfinite(dt) else 0.0):
        out["missing_s"] = expected - duration
    return out


def _event(e: dict, log: RunLog) -> dict:
    start = _int(log.metadata.get(schemas.RUN_METADATA, {}).get("start_time_ns"))
    ts = e.get("timestamp") or {}
    t_ns = int(ts.get("sec", 0)) * 1_000_000_000 + int(ts.get("nsec", 0))
    return {"t_s": (t_ns - start) / 1e9 if start is not None else t_ns / 1e9, "level": e.get("level"),
            "message": e.get("message")}


def _json_list(text) -> list:
    try:
        value = json.loads(text or "[]")
    except (TypeError, ValueError):
        return []
    return [v for v in value if isinstance(v, dict)] if isinstance(value, list) else []


def _finished(end: dict) -> bool:
    """False for a run_end its writer wrote after the run process died (the run did not end)."""
    return str(end.get("run_finished", "true")).lower() != "false"


def _float(v) -> float | None:
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def _int(v) -> int | None:
    try:
        return int(v)
    except (TypeError, ValueError):
        return None


def require_run_log(log: RunLog) -> None:
    """An MCAP file from another program (no run metadata, none of the contract's topics) is
    bad input, not a partial run."""
    ours = {schemas.STATE_TOPIC, schemas.REFERENCE_TOPIC, schemas.COMMAND_TOPIC}
    if not {schemas.RUN_METADATA, "pneumactl.recovered"} & set(log.metadata) and not ours & set(log.channels):
        from ..errors import BadInputFile

        raise BadInputFile(f"{log.path}: not a pneumactl run log (no {schemas.RUN_METADATA} metadata and none of "
                           f"the topics {', '.join(sorted(ours))})")


def analyze(log: RunLog) -> dict:
    require_run_log(log)
    report = {"general": general(log)}
    ch = Channels(log.table())
    for name, section in SECTIONS:
        part = section(ch, log)
        if part:
            report[name] = part
    return report


def report_from_sections(log: RunLog, times: tuple[int, float, float, float], **sections: dict | None) -> dict:
    """`analyze`'s report of a streamed log (`stream.stream_report`): its general part, and the
    sections it streams (the others do not apply to it, or it would not have been streamed)."""
    report = {"general": general(log, times)}
    for name, _ in SECTIONS:
        if sections.get(name):
            report[name] = sections[name]
    return report


NO_HOP = {"hops": [], "count": 0, "bounces": 0, "note": "no hop: the foot never left the ground (the housing never lifted it)"}


def _controller_name(log: RunLog) -> str:
    return log.metadata.get(schemas.RUN_METADATA, {}).get("controller", "")


# a log whose report columns decode to more than this is reported in passes over its chunks
# (`stream.stream_report`: memory flat in the log's length) rather than read whole (one pass, the
# fastest: an hour of MRAC at 1 kHz decodes to 259 MB, of a hopper to 288 MB, each reported in about 2 s)
ANALYZE_MEMORY_BYTES = 384 * 2**20


def analyze_file(path, columns: dict[str, tuple[str, ...]], memory_bytes: int | None = None,
                 log_times: bool = False, max_listed: int | None = None, on_progress=None) -> dict:
    """The report of the log at ``path`` from these columns: read whole when they fit in
    ``memory_bytes`` (default ANALYZE_MEMORY_BYTES), else streamed (read whole after all when it
    cannot be: a damaged log, or a section without an accumulator, `stream.py`). No report reads
    the log times (``log_times``: keep them anyway). ``max_listed``:
    see `limit_listed`; ``on_progress(pass, rows read, rows)``: a streamed report's progress."""
    from ..log.reader import channel_plan, read_log

    budget = ANALYZE_MEMORY_BYTES if memory_bytes is None else memory_bytes
    plan = channel_plan(path, columns)
    if plan is not None and sum(8 * len(f) * n for f, n in plan.values()) > budget:
        from .stream import NotStreamable, stream_report

        try:
            return stream_report(path, columns, max_listed, plan, on_progress)
        except NotStreamable:
            pass
    return limit_listed(analyze(read_log(path, columns=columns, log_times=log_times)), max_listed)


def limit_listed(report: dict, max_listed: int | None) -> dict:
    """The report with at most ``max_listed`` of chapter II's steps, of the hops and of the
    oscillation's cycles listed (the first ones): `steps_count` says how many steps there were, the
    hop and cycle reports' `count` how many of those; every other figure is still over all of them
    (None: all listed, as `analyze` does)."""
    if max_listed is None:
        return report
    c2 = report.get("chapter2") or {}
    if len(c2.get("steps", ())) > max_listed:
        c2["steps_count"] = len(c2["steps"])
        c2["steps"] = c2["steps"][:max_listed]
    for section, key in (("hopping", "hops"), ("oscillation", "cycles")):
        part = report.get(section) or {}
        if len(part.get(key, ())) > max_listed:
            part[key] = part[key][:max_listed]
    return report


def scalar_metrics(report: dict) -> dict[str, float]:
    """The headline numbers of a report, flat, for comparing runs side by side."""
    g = report["general"]
    out = {"duration_s": g["duration_s"], "samples": float(g["samples"])}
    c2 = report.get("chapter2", {})
    steps = c2.get("steps", [])
    if steps:
        rises = [s["rise_time_s"] for s in steps if math.isfinite(s["rise_time_s"])]
        out["mean_rise_time_s"] = float(np.mean(rises)) if rises else math.nan
        out["min_rise_time_s"] = float(min(rises)) if rises else math.nan
        out["max_rise_time_s"] = float(max(rises)) if rises else math.nan
        out["max_overshoot_pct"] = float(max(s["overshoot_pct"] for s in steps))
        for plateau in ("upper", "lower"):
            key = f"max_steady_state_error_{plateau}_m"
            if key in c2:
                out[key] = c2[key]
    if "tracking" in c2:
        out["max_tracking_error_m"] = c2["tracking"]["max_error_m"]
        out["rms_tracking_error_m"] = c2["tracking"]["rms_error_m"]
    if "force_tracking" in c2:
        out["force_amplitude_ratio"] = c2["force_tracking"]["amplitude_ratio"]
        out["force_phase_lag_deg"] = c2["force_tracking"]["phase_lag_deg"]
    for name, e in c2.get("estimates", {}).items():
        out[f"final_{name}"] = e["final_value"]
    for i, pc in enumerate(c2.get("payload_changes", [])):
        for name, s in pc["estimates"].items():
            out[f"payload_change_{i}_shift_{name}"] = s["shift"]
    hop = report.get("hopping") or {}
    for key in ("steady_t_hop_s", "steady_t_hop_spread", "steady_t_air_s", "steady_apex_m", "steady_foot_clearance_m",
                "air_per_hop_g", "air_energy_per_hop_j", "valve_switchings_per_hop"):
        if hop.get(key) is not None:
            out[key] = hop[key]
    if hop:
        out["bounces"] = float(hop["bounces"])
    osc = report.get("oscillation") or {}
    for key in ("steady_amplitude_m", "steady_amplitude_spread", "steady_period_s", "steady_period_spread",
                "air_per_cycle_g", "air_energy_per_cycle_j"):
        if osc.get(key) is not None:
            out[key] = osc[key]
    return out


def compare(reports: list[dict]) -> dict:
    flat = [scalar_metrics(r) for r in reports]
    keys = [k for k in flat[0] if all(k in f for f in flat[1:])]
    return {"metrics": {k: [f[k] for f in flat] for k in keys},
            "differences_from_first": {k: [f[k] - flat[0][k] for f in flat[1:]] for k in keys}}


def to_json(obj) -> str:
    return json.dumps(obj, indent=2, default=float)
