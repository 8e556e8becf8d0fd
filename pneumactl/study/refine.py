"""`pneumactl design hop --refine`: the ch. IV §3 design corrected by simulation.

The analytic design (Eq. 13-35) linearises the air springs and ignores the foot, the seal
friction and the valves, so a hopper flown with it misses the asked periods (the paper's own
Fig. 4-13: 0.35 s asked, 0.36 s got; flight 0.10 s asked, 0.14 s got). Here the hopper is
simulated with its controller, the steady T_hop and T_air measured (the `hopping` report), and
the request handed to the design is corrected until the simulation gives what was asked:
Broyden's method on q = (T_hop', T_air') -> (T_hop, T_air) simulated, starting from q = asked
and the identity (the design is nearly right, so its Jacobian is nearly one). Each q is turned
into P_a0, P_b0, E_d by the same design, so what comes out is a design the controller flies.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

TEMPLATES = {"hop-energetic": "hop-case-2", "hop-solenoid": "hop-solenoid-case-2"}  # gains, plant settings


@dataclass(frozen=True)
class RefineStep:
    iteration: int
    request_t_hop_s: float  # what the design was asked for this time
    request_t_air_s: float
    p_a0_pa: float
    p_b0_pa: float
    e_d_j: float
    t_hop_s: float  # what the simulation gave (steady medians)
    t_air_s: float

    def error(self, t_hop_s: float, t_air_s: float) -> tuple[float, float]:
        """Relative misses of the asked periods."""
        return (self.t_hop_s - t_hop_s) / t_hop_s, (self.t_air_s - t_air_s) / t_air_s


def _simulate(controller: str, rig, request: np.ndarray, template: str, settings=()):
    from ..analyze.hopping import hopping_report
    from ..control.hop_energetic import design_for
    from ..errors import PneumactlError
    from ..sim.engine import build, simulate
    from ..sim.scenario import load_scenario

    design = design_for(controller, rig, float(request[0]), float(request[1]))
    duration = max(3.0, 9.0 * float(request[0]))  # three hops to settle, then about six steady ones
    sc = load_scenario(template, [*settings, f"controller.t_hop_s={float(request[0])!r}",
                                  f"controller.t_air_s={float(request[1])!r}", f"scenario.duration_s={duration!r}"])
    res = simulate(build(sc, rig))
    if res.fault is not None:
        raise PneumactlError(f"the simulated hopper faulted at T_hop' = {request[0]:.4g} s, T_air' = {request[1]:.4g} s: "
                        f"{res.fault}")
    rep = hopping_report(res.column("/rig/state", "t_s"), res.column("/rig/state", "x_m"),
                         res.column("/rig/state", "y_m"))
    if not rep or "steady_t_hop_s" not in rep:
        raise PneumactlError(f"the simulated hopper did not hop steadily at T_hop' = {request[0]:.4g} s, "
                        f"T_air' = {request[1]:.4g} s")
    return design, rep["steady_t_hop_s"], rep["steady_t_air_s"]


# what refine sets itself on every simulation (the controller's keys, in any unit): a --set of these would fight it
REFINE_SETS = ("t_hop", "t_air", "p_a0", "e_d")


def check_settings(controller: str, settings) -> tuple[str, ...]:
    """The controller's settings for every simulation of a refinement (`design hop --set`), checked
    on its template scenario before any simulation: only controller.KEY=VALUE, not what refine sets."""
    from ..errors import UsageError
    from ..sim.scenario import load_scenario

    settings = tuple(settings or ())
    for item in settings:
        key = item.split("=", 1)[0].strip()
        if not key.startswith("controller."):
            raise UsageError(f"--set {item}: refine takes only the controller's settings (controller.KEY=VALUE); "
                             "the simulated plant's come from --overlay")
        name = key[len("controller."):]
        if any(name == k or name.startswith(k + "_") for k in REFINE_SETS):
            raise UsageError(f"--set {item}: refine sets {key} itself on every simulation (it is what it corrects)")
    load_scenario(TEMPLATES[controller], list(settings))  # an unknown key or a bad value: one line, exit 2
    return settings


def refine_hop(controller: str, rig, t_hop_s: float, t_air_s: float, *, tolerance: float = 0.01,
               max_iterations: int = 8, progress: Callable[[RefineStep], None] | None = None,
               settings: tuple[str, ...] = ()) -> dict:
    """Iterate until both steady periods are within `tolerance` (relative) of the asked ones or
    `max_iterations` simulations were run. Returns the analytic design, each step and the
    refined one (the last step's, or the best when it did not converge)."""
    from ..control.hop_energetic import design_for
    from ..errors import UsageError

    if controller not in TEMPLATES:
        raise UsageError(f"--controller {controller}: refine flies hop-energetic or hop-solenoid")
    analytic = design_for(controller, rig, t_hop_s, t_air_s)
    if analytic.warnings:  # an infeasible request is refused before any simulation (exit 2, the limit named)
        raise UsageError(f"the design cannot be built: {analytic.warnings[0]}")
    from ..analyze.hopping import LIFT_M, MIN_FLIGHT_S

    if analytic.h_m < 2 * LIFT_M or t_air_s < MIN_FLIGHT_S:  # no simulated foot sensor could time such hops
        raise UsageError(f"the design cannot be flown: a {t_air_s:g} s flight lifts the foot {analytic.h_m * 1e3:.3g} mm, "
                         f"below what the hop detection sees (a flight of {MIN_FLIGHT_S:g} s and {LIFT_M * 1e3:g} mm "
                         "of foot clearance at least)")
    target = np.array([t_hop_s, t_air_s])
    q = target.copy()
    jac = np.eye(2)
    steps: list[RefineStep] = []
    prev = None
    for k in range(1, max_iterations + 1):
        design, t_hop, t_air = _simulate(controller, rig, q, TEMPLATES[controller], settings)
        step = RefineStep(k, float(q[0]), float(q[1]), design.pa0_pa, design.pb0_pa, design.e_d_j, t_hop, t_air)
        steps.append(step)
        if progress is not None:
            progress(step)
        f = np.array([t_hop, t_air]) - target
        if np.all(np.abs(f) <= tolerance * target):
            break
        if prev is not None:  # Broyden's update of the request -> result Jacobian
            dq, df = q - prev[0], f - prev[1]
            if float(dq @ dq) > 0.0:
                jac = jac + np.outer(df - jac @ dq, dq) / float(dq @ dq)
        prev = (q.copy(), f)
        try:
            dq_next = -np.linalg.solve(jac, f)
        except np.linalg.LinAlgError:
            dq_next = -f
        q = q + dq_next
        q[1] = min(max(q[1], 0.2 * t_air_s), 0.95 * q[0])  # a flight shorter than the hop
        if q[0] <= 0.0 or not np.all(np.isfinite(q)):
            break
        trial = design_for(controller, rig, float(q[0]), float(q[1]))
        if trial.warnings:
            raise UsageError(f"refining left the designs that can be built at T_hop' = {q[0]:.4g} s, "
                             f"T_air' = {q[1]:.4g} s: {trial.warnings[0]}")
    best = min(steps, key=lambda s: max(abs(e) for e in s.error(t_hop_s, t_air_s)))
    converged = max(abs(e) for e in best.error(t_hop_s, t_air_s)) <= tolerance
    return {"controller": controller, "rig": rig.name, "t_hop_s": t_hop_s, "t_air_s": t_air_s,
            "tolerance": tolerance, "analytic": analytic, "steps": steps, "refined": best, "converged": converged,
            "iterations": len(steps), "settings": list(settings)}


def refined_json(result: dict) -> dict:
    a, best = result["analytic"], result["refined"]
    e_hop, e_air = best.error(result["t_hop_s"], result["t_air_s"])
    return {
        "controller": result["controller"], "rig": result["rig"], "t_hop_s": result["t_hop_s"],
        "t_air_s": result["t_air_s"], "tolerance": result["tolerance"], "converged": result["converged"],
        "iterations": result["iterations"], "settings": result.get("settings", []),
        "analytic": {"p_a0_pa": a.pa0_pa, "p_b0_pa": a.pb0_pa, "e_d_j": a.e_d_j,
                     "simulated_t_hop_s": result["steps"][0].t_hop_s, "simulated_t_air_s": result["steps"][0].t_air_s},
        "refined": {"p_a0_pa": best.p_a0_pa, "p_b0_pa": best.p_b0_pa, "e_d_j": best.e_d_j,
                    "simulated_t_hop_s": best.t_hop_s, "simulated_t_air_s": best.t_air_s,
                    "t_hop_error": e_hop, "t_air_error": e_air,
                    "request_t_hop_s": best.request_t_hop_s, "request_t_air_s": best.request_t_air_s},
        "steps": [{"iteration": s.iteration, "request_t_hop_s": s.request_t_hop_s, "request_t_air_s": s.request_t_air_s,
                   "p_a0_pa": s.p_a0_pa, "p_b0_pa": s.p_b0_pa, "e_d_j": s.e_d_j, "t_hop_s": s.t_hop_s,
                   "t_air_s": s.t_air_s} for s in result["steps"]],
    }
