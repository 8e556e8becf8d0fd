"""One PNG per simulated claim scenario in the paper's panel layout (position, error, estimates;
or force and its error), our law and the paper's literal law overlaid."""

from __future__ import annotations

from pathlib import Path


def plot_claims(claims, folder: Path, duration_s: float | None = None) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..analyze.plot import save_figure
    from .check import _simulate

    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for scenario in sorted({c.scenario for c in claims if c.scenario}):
        laws = sorted({law for c in claims if c.scenario == scenario for law in c.laws})
        runs = {law: _simulate(scenario, law, duration_s) for law in laws}
        position = "x_d_m" in next(iter(runs.values())).channels["/controller/reference"]
        names = (["x", "e", "f_v_hat_n_s_m", "f_cpos_hat_n", "f_cneg_hat_n"] if position else ["f", "ef"])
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
        first = next(iter(runs.values()))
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
