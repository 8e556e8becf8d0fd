"""One PNG per simulated claim scenario in the paper's panel layout (position, error, estimates;
or force and its error), our law and the paper's literal law overlaid."""

from __future__ import annotations

from pathlib import Path


def plot_claims(claims, folder: Path, duration_s: float | None = None, overlay: list[str] = ()) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..analyze.plot import save_figure
    from .check import _simulate

    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for scenario in sorted({c.scenario for c in claims if c.scenario}):
        laws = sorted({law for c in claims if c.scenario == scenario for law in c.laws})
        runs = {law: _simulate(scenario, law, duration_s, list(overlay)) for law in laws}
        first = next(iter(runs.values()))
        reference = first.channels.get("/controller/reference", ())
        position = "x_d_m" in reference
        force = not position and "f_d_n" in reference and "f_a_n" in first.channels["/rig/state"]
        if not (position or force):  # ch. III A1 / ch. IV laws: the rig's own measured channels
            out.append(_measured_panels(plt, save_figure, runs, scenario, claims, folder))
            continue
        estimated = [n for n in ("f_v_hat_n_s_m", "f_cpos_hat_n", "f_cneg_hat_n")
                     if n in first.channels.get("/controller/estimate", ())]  # the MRAC's friction estimates
        names = (["x", "e", *estimated] if position else ["f", "ef"])
        fig, axes = plt.subplots(len(names), 1, figsize=(8, 1.7 * len(names) + 1), sharex=True)
        for law, res in runs.items():
            t = res.column("/rig/state", "t_s")
            if position:
                x, xd = res.column("/rig/state", "x_m") * 1e3, res.column("/controller/reference", "x_d_m") * 1e3
                axes[0].plot(t, x, lw=1, label=f"x ({law} law)")
                axes[1].plot(t, xd - x, lw=0.8, label=law)
                te = res.column("/controller/estimate", "t_s")
                for ax, n in zip(axes[2:], names[2:]):
                    ax.plot(te, res.column("/controller/estimate", n), lw=1, label=law)
                    ax.set_ylabel(n, fontsize=7)
            else:
                fa, fd = res.column("/rig/state", "f_a_n"), res.column("/controller/reference", "f_d_n")
                axes[0].plot(t, fa, lw=1, label=f"F_a ({law} law)")
                axes[1].plot(t, fa - fd, lw=0.8, label=law)
        if position:
            axes[0].plot(first.column("/rig/state", "t_s"), first.column("/controller/reference", "x_d_m") * 1e3,
                         "k--", lw=0.8, label="x_d")
            axes[0].set_ylabel("position [mm]")
            axes[1].set_ylabel("x_d - x [mm]")
        else:
            axes[0].plot(first.column("/rig/state", "t_s"), first.column("/controller/reference", "f_d_n"), "k--",
                         lw=0.8, label="F_d")
            axes[0].set_ylabel("force [N]")
            axes[1].set_ylabel("F_a - F_d [N]")
        for ax in axes:
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=7)
        axes[-1].set_xlabel("time [s]")
        figs = ", ".join(sorted({c.figure for c in claims if c.scenario == scenario}))
        axes[0].set_title(f"{figs}: {scenario}")
        fig.tight_layout()
        out.append(save_figure(fig, folder / f"{scenario}.png", "--plot"))
    return out


# /rig/state fields by their unit suffix: (panel label, scale to the shown unit)
_GROUPS = (("_m_s", "velocity [m/s]", 1.0), ("_m", "position [mm]", 1e3), ("_pa", "pressure [kPa abs]", 1e-3),
           ("_n", "force [N]", 1.0))


def _measured_panels(plt, save_figure, runs, scenario, claims, folder):
    """One panel per kind of measured quantity (positions, pressures, forces), every law overlaid."""
    first = next(iter(runs.values()))
    fields = [f for f in first.channels["/rig/state"] if f != "t_s"]
    panels = []
    for suffix, label, scale in _GROUPS:
        group = [f for f in fields if f.endswith(suffix) and not any(f.endswith(s) for s, _, _ in _GROUPS
                                                                         if len(s) > len(suffix) and s.endswith(suffix))]
        if group:
            panels.append((label, scale, group))
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 1.7 * len(panels) + 1), sharex=True, squeeze=False)
    for ax, (label, scale, group) in zip(axes[:, 0], panels):
        for law, res in runs.items():
            t = res.column("/rig/state", "t_s")
            for f in group:
                ax.plot(t, res.column("/rig/state", f) * scale, lw=0.9, label=f"{f} ({law} law)")
        ax.set_ylabel(label, fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=2)
    axes[-1, 0].set_xlabel("time [s]")
    figs = ", ".join(sorted({c.figure for c in claims if c.scenario == scenario}))
    axes[0, 0].set_title(f"{figs}: {scenario} (measured channels)")
    fig.tight_layout()
    return save_figure(fig, folder / f"{scenario}.png", "--plot")
