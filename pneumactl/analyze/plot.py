"""Paper-style panels from run logs (cf. Figs. 2-3, 2-5 ... 2-10): position and
reference, position error, and each adaptive estimate; or force and reference with
the force error.  Several logs overlay in the same panels."""

from __future__ import annotations

from pathlib import Path

from ..log import schemas
from ..log.reader import RunLog

ESTIMATE_LABELS = {"f_v_hat_n_s_m": "F_v estimate [N s/m]", "f_cpos_hat_n": "F_cpos estimate [N]",
                   "f_cneg_hat_n": "F_cneg estimate [N]"}


def _col(log: RunLog, topic: str, name: str):
    c = log.channels.get(topic)
    if c is None or name not in c.fields:
        return None
    return c.rows[:, c.fields.index(name)]


def plot_logs(logs: list[RunLog], path: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = logs[0]
    position = _col(first, schemas.REFERENCE_TOPIC, "x_d_m") is not None
    estimates = [e for e in ESTIMATE_LABELS if _col(first, schemas.ESTIMATE_TOPIC, e) is not None]
    n = 2 + (len(estimates) if position else 0)
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.0 + 1.6 * n), sharex=True)
    for log in logs:
        label = Path(log.path).name
        t = _col(log, schemas.STATE_TOPIC, "t_s")
        if t is None:
            continue
        if position:
            ref, x = _col(log, schemas.REFERENCE_TOPIC, "x_d_m"), _col(log, schemas.STATE_TOPIC, "x_m")
            k = min(len(ref), len(x))
            axes[0].plot(t[:k], x[:k] * 1e3, lw=1.0, label=f"x ({label})")
            axes[0].plot(t[:k], ref[:k] * 1e3, "k--", lw=0.8, label="x_d" if log is first else None)
            axes[1].plot(t[:k], (ref[:k] - x[:k]) * 1e3, lw=0.8, label=label)
            for ax, name in zip(axes[2:], estimates):
                est_t, est = _col(log, schemas.ESTIMATE_TOPIC, "t_s"), _col(log, schemas.ESTIMATE_TOPIC, name)
                if est is not None:
                    ax.plot(est_t, est, lw=1.0, label=label)
        else:
            f_d, f_a = _col(log, schemas.REFERENCE_TOPIC, "f_d_n"), _col(log, schemas.STATE_TOPIC, "f_a_n")
            if f_d is None or f_a is None:
                continue
            k = min(len(f_d), len(f_a))
            axes[0].plot(t[:k], f_a[:k], lw=1.0, label=f"F_a ({label})")
            axes[0].plot(t[:k], f_d[:k], "k--", lw=0.8, label="F_d" if log is first else None)
            axes[1].plot(t[:k], f_a[:k] - f_d[:k], lw=0.8, label=label)
    if position:
        axes[0].set_ylabel("position [mm]")
        axes[1].set_ylabel("error x_d - x [mm]")
        for ax, name in zip(axes[2:], estimates):
            ax.set_ylabel(ESTIMATE_LABELS[name], fontsize=8)
    else:
        axes[0].set_ylabel("actuator force [N]")
        axes[1].set_ylabel("F_a - F_d [N]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="best")
    axes[-1].set_xlabel("time [s]")
    run = first.metadata.get(schemas.RUN_METADATA, {})
    axes[0].set_title(f"{run.get('controller', '?')} on {run.get('rig', '?')}, {run.get('scenario', '?')}")
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
