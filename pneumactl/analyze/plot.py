"""Paper-style panels from run logs (cf. Figs. 2-3, 2-5 ... 2-10): position and
reference, position error, and each adaptive estimate; or force and reference with
the force error; or, for the hoppers and the oscillator of ch. IV (Figs. 4-6 ... 4-11,
4-14 ... 4-18, 4-21 ... 4-24), housing and foot, the pressures with the scheduled P_ad,
desired and actual velocity, and the valve signals; or, for a run that met a wall (Figs. 2-14,
3-8, 3-9, 3-15 ... 3-17), the contact and actuator forces, position, velocity, pressures and the
valve command; or, for the 2-DOF arm's teach and playback runs (Fig. 2-16), the X position, the Z
force and the Z position.  Several logs overlay in the same panels: a teach log and its playback
side by side is Fig. 2-16."""

from __future__ import annotations

from pathlib import Path

from ..log import schemas
from ..log.reader import RunLog
from .valves import COMMAND_PATTERNS, valve_roles

ESTIMATE_LABELS = {"f_v_hat_n_s_m": "F_v estimate [N s/m]", "f_cpos_hat_n": "F_cpos estimate [N]",
                   "f_cneg_hat_n": "F_cneg estimate [N]"}


def _col(log: RunLog, topic: str, name: str):
    c = log.channels.get(topic)
    if c is None or name not in c.fields:
        return None
    return c.rows[:, c.fields.index(name)]


# what the ch. IV panels read beyond the report's columns (`analyze --plot` decodes these too)
PLOT_COLUMNS = {
    schemas.STATE_TOPIC: ("t_s", "x_m", "y_m", "xdot_m_s", "p_a_pa", "p_b_pa", "f_ext_n", "f_a_n", "z_m", "f_z_n"),
    schemas.REFERENCE_TOPIC: ("t_s", "p_ad_pa", "p_bd_pa", "xdot_d_m_s", "x_d_m", "f_d_n", "f_dz_n"),
    schemas.ESTIMATE_TOPIC: ("t_s", "f_az_n"),
    schemas.COMMAND_TOPIC: ("t_s", *COMMAND_PATTERNS),
}
SWITCH_STEP = 2.5  # on/off states (-1, 0, +1: exhaust, closed, supply) drawn this far apart, one above another


def _series(name: str, log_label: str) -> str:
    """A legend entry: the series, and the log's name when several logs share a panel."""
    return f"{name} ({log_label})" if log_label else name
CONTACT_N = 2.0  # as the contact report: a load cell above 2 N is in contact


def _kind(log: RunLog) -> str | None:
    if _col(log, schemas.STATE_TOPIC, "z_m") is not None and _col(log, schemas.REFERENCE_TOPIC, "f_dz_n") is not None:
        return "arm"  # ch. II A3: a teach or playback run on the 2-DOF arm
    f_ext = _col(log, schemas.STATE_TOPIC, "f_ext_n")
    if f_ext is not None and len(f_ext) and abs(f_ext).max() > CONTACT_N:
        return "contact"  # ch. III (and ch. II A2): a run that met its environment
    if _col(log, schemas.REFERENCE_TOPIC, "x_d_m") is not None and _col(log, schemas.STATE_TOPIC, "x_m") is not None:
        return "position"
    if _col(log, schemas.REFERENCE_TOPIC, "f_d_n") is not None and _col(log, schemas.STATE_TOPIC, "f_a_n") is not None:
        return "force"
    if _col(log, schemas.STATE_TOPIC, "x_m") is not None and (
            _col(log, schemas.STATE_TOPIC, "y_m") is not None or _col(log, schemas.REFERENCE_TOPIC, "p_ad_pa") is not None):
        return "energetic"  # a hopper (foot sensor) or the oscillator (scheduled pressure)
    return None


def _contact(log: RunLog, ax_of: dict, label: str) -> None:
    """Figs. 2-14, 3-8, 3-9, 3-15 ... 3-17: the contact force with the actuator's (and F_d), the
    position (and x_d), the velocity (and x_d'), the pressures (and their set-points), the valves."""
    st, ref = schemas.STATE_TOPIC, schemas.REFERENCE_TOPIC
    t = _col(log, st, "t_s")

    def draw(panel, series):
        for name, v, style, scale in series:
            if v is not None:
                k = min(len(t), len(v))
                ax_of["contact", panel].plot(t[:k], v[:k] * scale, style, lw=0.9 if style == "-" else 0.7,
                                             label=_series(name, label))

    draw("f", (("F_ext load cell", _col(log, st, "f_ext_n"), "-", 1.0), ("F_a", _col(log, st, "f_a_n"), "-", 1.0),
               ("F_d", _col(log, ref, "f_d_n"), "k--", 1.0)))
    draw("x", (("x", _col(log, st, "x_m"), "-", 1e3), ("x_d", _col(log, ref, "x_d_m"), "k--", 1e3)))
    draw("v", (("x'", _col(log, st, "xdot_m_s"), "-", 1.0), ("x'_d", _col(log, ref, "xdot_d_m_s"), "k--", 1.0)))
    draw("p", (("P_a", _col(log, st, "p_a_pa"), "-", 1e-5), ("P_b", _col(log, st, "p_b_pa"), "-", 1e-5),
               ("P_ad", _col(log, ref, "p_ad_pa"), "k--", 1e-5), ("P_bd", _col(log, ref, "p_bd_pa"), "k:", 1e-5)))
    _valve_signals(log, ax_of["contact", "u"], label)


def _arm(log: RunLog, ax_of: dict, label: str) -> None:
    """Fig. 2-16: X position (and the taught x_d of a playback), the Z actuator force with its
    set-point (and a teach run's load cell), the Z position."""
    st, ref, est = schemas.STATE_TOPIC, schemas.REFERENCE_TOPIC, schemas.ESTIMATE_TOPIC
    t = _col(log, st, "t_s")
    for panel, series in (("x", (("x", _col(log, st, "x_m"), "-", 1e3), ("x_d", _col(log, ref, "x_d_m"), "k--", 1e3))),
                          ("f", (("F_az", _col(log, est, "f_az_n"), "-", 1.0),
                                 ("F_dz", _col(log, ref, "f_dz_n"), "--", 1.0),
                                 ("load cell f_z", _col(log, st, "f_z_n") if _col(log, ref, "x_d_m") is None else None,
                                  ":", 1.0))),
                          ("z", (("z", _col(log, st, "z_m"), "-", 1e3),))):
        for name, v, style, scale in series:
            if v is not None:
                k = min(len(t), len(v))
                ax_of["arm", panel].plot(t[:k], v[:k] * scale, style, lw=0.9 if style == "-" else 0.7,
                                         label=_series(name, label))


def _energetic(log: RunLog, ax_of: dict, label: str) -> None:
    """Figs. 4-6 ... 4-11 (4-14 ... 4-18, 4-21 ... 4-24): x and y, P_a with P_ad and P_b,
    x' with x'_d, the valve signals."""
    st, ref = schemas.STATE_TOPIC, schemas.REFERENCE_TOPIC
    t = _col(log, st, "t_s")
    x, y = _col(log, st, "x_m"), _col(log, st, "y_m")
    ax = ax_of["energetic", "x"]
    ax.plot(t, x * 1e3, lw=1.0, label=_series("x housing", label))
    if y is not None:
        ax.plot(t, y * 1e3, lw=1.0, label=_series("y foot", label))
    pa, pb, p_ad = _col(log, st, "p_a_pa"), _col(log, st, "p_b_pa"), _col(log, ref, "p_ad_pa")
    ax = ax_of["energetic", "p"]
    for name, v, style in (("P_a", pa, "-"), ("P_ad", p_ad, "k--"), ("P_b", pb, "-")):
        if v is not None:
            k = min(len(t), len(v))
            ax.plot(t[:k], v[:k] / 1e5, style, lw=0.9 if style == "-" else 0.7, label=_series(name, label))
    xd, xd_d = _col(log, st, "xdot_m_s"), _col(log, ref, "xdot_d_m_s")
    ax = ax_of["energetic", "v"]
    for name, v, style in (("x'", xd, "-"), ("x'_d", xd_d, "k--")):
        if v is not None:
            k = min(len(t), len(v))
            ax.plot(t[:k], v[:k], style, lw=0.9 if style == "-" else 0.7, label=_series(name, label))
    _valve_signals(log, ax_of["energetic", "u"], label)


def _valve_signals(log: RunLog, ax, label: str) -> None:
    """Each valve's command, found by role in the run's metadata: volts of a proportional valve;
    on/off valves' states stacked (the first raised by 2.5 above the next) so that none hides
    another where they switch together."""
    cmd = schemas.COMMAND_TOPIC
    ct = _col(log, cmd, "t_s")
    if ct is None:
        return
    valves = [v for v in valve_roles(log) if _col(log, cmd, v.field) is not None]
    solenoids = [v for v in valves if v.solenoid]
    for v in valves:
        lift = SWITCH_STEP * (len(solenoids) - 1 - solenoids.index(v)) if v.solenoid else 0.0
        text = f"s_{v.name}" if v.solenoid else f"u_{v.name} [V]"
        ax.step(ct, _col(log, cmd, v.field) + lift, where="post", lw=0.8,
                label=_series(f"{text} + {lift:g}" if lift else text, label))


def plot_logs(logs: list[RunLog], path: str | Path) -> Path:
    """Panels for each kind of run present (position runs: position, error, estimates; force
    runs: force, error); each log is drawn in the panels of its kind."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    kinds = [_kind(log) for log in logs]
    estimates = [e for e in ESTIMATE_LABELS
                 if any(k == "position" and _col(log, schemas.ESTIMATE_TOPIC, e) is not None
                        for log, k in zip(logs, kinds))]
    panels: list[tuple[str, str]] = []  # (kind, what)
    if "position" in kinds:
        panels += [("position", "x"), ("position", "error")] + [("position", e) for e in estimates]
    if "force" in kinds:
        panels += [("force", "f"), ("force", "error")]
    if "energetic" in kinds:
        panels += [("energetic", "x"), ("energetic", "p"), ("energetic", "v"), ("energetic", "u")]
    if "contact" in kinds:
        panels += [("contact", "f"), ("contact", "x"), ("contact", "v"), ("contact", "p"), ("contact", "u")]
    if "arm" in kinds:
        panels += [("arm", "x"), ("arm", "f"), ("arm", "z")]
    if not panels:
        from ..errors import BadInputFile

        raise BadInputFile("--plot: no log holds a position or force reference with its response, or a hopper's "
                           "or oscillator's motion")
    n = len(panels)
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.0 + 1.6 * n), sharex=True, squeeze=False)
    ax_of = {panel: ax for panel, ax in zip(panels, axes[:, 0])}
    drawn_reference: set[str] = set()
    for log, kind in zip(logs, kinds):
        t = _col(log, schemas.STATE_TOPIC, "t_s")
        if kind is None or t is None:
            continue
        label = Path(log.path).name if len(logs) > 1 else ""  # one log: its name is in the title
        if kind == "energetic":
            _energetic(log, ax_of, label)
        elif kind == "contact":
            _contact(log, ax_of, label)
        elif kind == "arm":
            _arm(log, ax_of, label)
        elif kind == "position":
            ref, x = _col(log, schemas.REFERENCE_TOPIC, "x_d_m"), _col(log, schemas.STATE_TOPIC, "x_m")
            k = min(len(ref), len(x), len(t))
            ax_of["position", "x"].plot(t[:k], x[:k] * 1e3, lw=1.0, label=_series("x", label))
            ax_of["position", "x"].plot(t[:k], ref[:k] * 1e3, "k--", lw=0.8,
                                        label=None if "x" in drawn_reference else "x_d")
            ax_of["position", "error"].plot(t[:k], (ref[:k] - x[:k]) * 1e3, lw=0.8, label=label or None)
            drawn_reference.add("x")
            for name in estimates:
                est_t, est = _col(log, schemas.ESTIMATE_TOPIC, "t_s"), _col(log, schemas.ESTIMATE_TOPIC, name)
                if est is not None:
                    ax_of["position", name].plot(est_t, est, lw=1.0, label=label or None)
        else:
            f_d, f_a = _col(log, schemas.REFERENCE_TOPIC, "f_d_n"), _col(log, schemas.STATE_TOPIC, "f_a_n")
            k = min(len(f_d), len(f_a), len(t))
            ax_of["force", "f"].plot(t[:k], f_a[:k], lw=1.0, label=_series("F_a", label))
            ax_of["force", "f"].plot(t[:k], f_d[:k], "k--", lw=0.8, label=None if "f" in drawn_reference else "F_d")
            ax_of["force", "error"].plot(t[:k], f_a[:k] - f_d[:k], lw=0.8, label=label or None)
            drawn_reference.add("f")
    labels = {("position", "x"): "position [mm]", ("position", "error"): "error x_d - x [mm]",
              ("force", "f"): "actuator force [N]", ("force", "error"): "F_a - F_d [N]",
              ("energetic", "x"): "position [mm]", ("energetic", "p"): "pressure [bar abs]",
              ("energetic", "v"): "velocity [m/s]", ("energetic", "u"): "valve command [V] or state",
              ("contact", "f"): "force [N]", ("contact", "x"): "position [mm]", ("contact", "v"): "velocity [m/s]",
              ("contact", "p"): "pressure [bar abs]", ("contact", "u"): "valve command [V]",
              ("arm", "x"): "X position [mm]", ("arm", "f"): "Z force [N]", ("arm", "z"): "Z position [mm]"}
    for panel, ax in ax_of.items():
        ax.set_ylabel(labels.get(panel) or ESTIMATE_LABELS[panel[1]], fontsize=8 if panel[1] in ESTIMATE_LABELS else None)
        ax.grid(alpha=0.3)
        if panel[1] in ("x", "f") or panel[0] in ("energetic", "contact", "arm"):
            ax.legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("time [s]")
    run = logs[0].metadata.get(schemas.RUN_METADATA, {})
    title = f"{run.get('controller', '?')} on {run.get('rig', '?')}, {run.get('scenario', '?')}"
    axes[0, 0].set_title(title if len(logs) == 1 else f"{len(logs)} runs, the first: {title}")
    fig.tight_layout()
    return save_figure(fig, path, "--plot")


def save_figure(fig, path: str | Path, option: str, dpi: int = 110) -> Path:
    """Write a figure (format from the file name) and close it; a path or format that cannot be
    written is a UsageError naming the option."""
    import matplotlib.pyplot as plt

    from ..errors import UsageError

    out = Path(path)
    try:
        if out.is_dir():
            raise UsageError(f"{option} {out}: is a folder; give a picture file name such as {out / 'runs.png'}")
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=dpi)
    except (OSError, ValueError) as exc:
        raise UsageError(f"{option} {out}: cannot write the picture: {getattr(exc, 'strerror', None) or exc}") from None
    finally:
        plt.close(fig)
    return out
