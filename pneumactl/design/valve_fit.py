"""Valve characterisation (ch. II Addendum A1, Eq. 35-36, Tables 2-1 and 2-2).

Two things are computed from a measured flow table (voltage, volumetric flow at
fixed upstream and downstream pressures):

* the discharge coefficient Cf from the catalogue's nominal operating point alone
  (Eq. 36, ch. II), as the dissertation does; and
* a least-squares fit of the full voltage -> spool -> area -> flow model with three
  physical parameters: Cf, the spool offset at the null voltage, and the spool
  travel per volt, with 95 % confidence intervals.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import BadInputFile, UsageError
from ..physics.iso6358 import equivalent_critical_ratio, sonic_conductance_from_cf_area
from ..physics.orifice import discharge_coefficient_from_nominal, psi
from ..physics.valves import ProportionalValve
from ..rig.flow_table import LOOKUP_HEADER, FlowTable


@dataclass(frozen=True)
class FlowConditions:
    """Pressures and temperature of a flow measurement (Table 2-1, ch. II)."""

    p_up_pa: float
    p_down_pa: float
    temperature_k: float
    density_kg_m3: float  # converts standard volumetric flow to mass flow (ch. II A1: 1.204)


@dataclass(frozen=True)
class NominalPoint:
    """The catalogue operating point used for Cf (ch. II A1)."""

    volume_flow_m3_s: float  # "the maximum volume flow rate is 100 litre/min"
    conditions: FlowConditions


def model_flow_m3_s(voltage_v, valve: ProportionalValve, cond: FlowConditions):
    """Standard volumetric flow through the valve at the test pressures (Table 2-2, col. 5)."""
    area = np.abs(valve.area(voltage_v))  # Table 2-2, col. 3
    mdot = area * psi(cond.p_up_pa, cond.p_down_pa, valve.discharge_coefficient, cond.temperature_k)  # Eq. (35), ch. II
    return mdot / cond.density_kg_m3  # Table 2-2, col. 5


def nominal_discharge_coefficient(valve: ProportionalValve, nominal: NominalPoint) -> dict:
    """Cf from the catalogue point, Eq. (36), ch. II: exactly, and with the paper's rounding.

    The dissertation rounds the nominal mass flow to 0.002 kg/s and C_m to 0.0309
    before dividing; that is where its Cf = 0.2939 comes from.
    """
    c = nominal.conditions
    mdot = nominal.volume_flow_m3_s * c.density_kg_m3
    exact = discharge_coefficient_from_nominal(mdot, valve.max_area_m2, c.p_up_pa, c.p_down_pa, c.temperature_k)
    c_m = float(psi(1.0, c.p_down_pa / c.p_up_pa, 1.0, 1.0))  # C_m of Eq. (35), ch. II
    rounded = discharge_coefficient_from_nominal(round(mdot, 3), valve.max_area_m2, c.p_up_pa, c.p_down_pa,
                                                 c.temperature_k, c_m=round(c_m, 4))
    return {"cf": exact, "cf_paper_rounding": rounded, "mass_flow_kg_s": mdot, "c_m": c_m,
            "area_max_m2": valve.max_area_m2}


@dataclass
class Parameter:
    name: str
    value: float
    ci95_low: float
    ci95_high: float
    unit: str


@dataclass
class FitResult:
    table: FlowTable
    conditions: FlowConditions
    nominal: dict
    nominal_valve: ProportionalValve
    fitted_valve: ProportionalValve
    parameters: list[Parameter]
    residual_rms_m3_s: float
    residual_max_m3_s: float
    nominal_rms_m3_s: float
    nominal_max_m3_s: float
    paper_rms_m3_s: float | None
    paper_max_m3_s: float | None
    iso_sonic_conductance_m3_s_pa: float
    iso_critical_ratio: float
    dof: int
    extra: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        l_min = 60_000.0
        out = {
            "table": self.table.path,
            "conditions": {"p_up_pa": self.conditions.p_up_pa, "p_down_pa": self.conditions.p_down_pa,
                           "temperature_k": self.conditions.temperature_k,
                           "density_kg_m3": self.conditions.density_kg_m3},
            "nominal": {"cf": self.nominal["cf"], "cf_paper_rounding": self.nominal["cf_paper_rounding"],
                        "mass_flow_kg_s": self.nominal["mass_flow_kg_s"], "c_m": self.nominal["c_m"],
                        "area_max_m2": self.nominal["area_max_m2"],
                        "rms_residual_l_min": self.nominal_rms_m3_s * l_min,
                        "max_residual_l_min": self.nominal_max_m3_s * l_min},
            "fit": {p.name: {"value": p.value, "ci95": [p.ci95_low, p.ci95_high]} for p in self.parameters},
            "rms_residual_l_min": self.residual_rms_m3_s * l_min,
            "max_residual_l_min": self.residual_max_m3_s * l_min,
            "paper_calc_rms_residual_l_min": None if self.paper_rms_m3_s is None else self.paper_rms_m3_s * l_min,
            "paper_calc_max_residual_l_min": None if self.paper_max_m3_s is None else self.paper_max_m3_s * l_min,
            "iso6358": {"sonic_conductance_m3_s_pa": self.iso_sonic_conductance_m3_s_pa,
                        "sonic_conductance_l_s_bar": self.iso_sonic_conductance_m3_s_pa * 1e8,
                        "critical_ratio": self.iso_critical_ratio},
            "degrees_of_freedom": self.dof,
        }
        return out


def _with(valve: ProportionalValve, cf: float, offset_m: float, gain_m_v: float) -> ProportionalValve:
    return replace(valve, discharge_coefficient=cf, spool_offset_m=offset_m, spool_gain_m_v=gain_m_v)


# the search range of (Cf, spool offset [mm], spool gain factor): far wider than any real valve
FIT_BOUNDS = ([1e-3, -0.5, 0.5], [2.0, 0.5, 2.0])


def fit_valve(table: FlowTable, valve: ProportionalValve, nominal: NominalPoint,
              conditions: FlowConditions) -> FitResult:
    """Least-squares fit of Cf, spool offset and spool gain to the measured flow."""
    from scipy.optimize import least_squares
    from scipy.stats import t as student_t

    nom = nominal_discharge_coefficient(valve, nominal)
    nominal_valve = replace(valve, discharge_coefficient=nom["cf"])
    measured = table.measured_flow_m3_s
    u = table.voltage_v
    gain0 = valve.spool_gain_m_v
    flow_scale = max(float(np.max(np.abs(measured))), 1e-12)

    # Parameters are scaled to order one: Cf, offset [mm], gain factor [-].
    def residuals(p):
        v = _with(valve, p[0], p[1] * 1e-3, p[2] * gain0)
        return (model_flow_m3_s(u, v, conditions) - measured) / flow_scale

    start = np.array([nom["cf"], 0.0, 1.0])
    sol = least_squares(residuals, start, bounds=FIT_BOUNDS, method="trf",
                        xtol=1e-12, ftol=1e-12, gtol=1e-12)
    n, k = len(u), len(start)
    dof = n - k
    if dof <= 0:
        raise UsageError(f"{table.path}: {n} rows cannot fit {k} parameters")
    res = sol.fun * flow_scale
    s2 = float(np.sum(res**2)) / dof
    jac = sol.jac * flow_scale
    try:
        cov = np.linalg.inv(jac.T @ jac) * s2
    except np.linalg.LinAlgError:
        raise BadInputFile(f"{table.path}: the table does not determine the valve parameters "
                           "(singular fit; are all voltages on one side of the null?)") from None
    half = student_t.ppf(0.975, dof) * np.sqrt(np.diag(cov))
    cf, off_mm, gfac = sol.x
    names = ("discharge coefficient", "spool offset", "spool gain")
    at_bound = [nm for nm, v, lo, hi in zip(names, sol.x, *FIT_BOUNDS) if min(v - lo, hi - v) <= 1e-9 * (hi - lo)]
    if at_bound or not np.isfinite(half).all():
        why = (f"the {' and '.join(at_bound)} ran into the edge of the search range" if at_bound
               else "the 95 % intervals are not finite")
        raise BadInputFile(f"{table.path}: the table does not determine the valve parameters ({why}); "
                           "is it a flow table of this valve?")
    params = [
        Parameter("discharge_coefficient", cf, cf - half[0], cf + half[0], ""),
        Parameter("spool_offset_m", off_mm * 1e-3, (off_mm - half[1]) * 1e-3, (off_mm + half[1]) * 1e-3, "m"),
        Parameter("spool_gain_m_v", gfac * gain0, (gfac - half[2]) * gain0, (gfac + half[2]) * gain0, "m/V"),
    ]
    fitted = _with(valve, cf, off_mm * 1e-3, gfac * gain0)

    nominal_res = model_flow_m3_s(u, nominal_valve, conditions) - measured
    paper_rms = paper_max = None
    if table.paper_calc_flow_m3_s is not None:
        pres = table.paper_calc_flow_m3_s - measured
        paper_rms, paper_max = float(np.sqrt(np.mean(pres**2))), float(np.max(np.abs(pres)))
    iso_c = sonic_conductance_from_cf_area(cf * fitted.max_area_m2)
    return FitResult(
        table=table, conditions=conditions, nominal=nom, nominal_valve=nominal_valve, fitted_valve=fitted,
        parameters=params,
        residual_rms_m3_s=float(np.sqrt(np.mean(res**2))), residual_max_m3_s=float(np.max(np.abs(res))),
        nominal_rms_m3_s=float(np.sqrt(np.mean(nominal_res**2))),
        nominal_max_m3_s=float(np.max(np.abs(nominal_res))),
        paper_rms_m3_s=paper_rms, paper_max_m3_s=paper_max,
        iso_sonic_conductance_m3_s_pa=iso_c, iso_critical_ratio=equivalent_critical_ratio(), dof=dof)




def export_lookup(fit: FitResult, path: str | Path, points: int = 401) -> Path:
    """Write a voltage <-> spool <-> orifice area <-> mass flow table a rig recipe can reference.

    ``cf_area_m2`` (= Cf A) is what the flow law needs at any pressures; the mass
    flow column is the flow at the table's test conditions, signed like the area.
    """
    v = fit.fitted_valve
    c = fit.conditions
    u = np.linspace(v.min_voltage_v, v.max_voltage_v, points)
    spool = v.spool_position(u)
    area = v.area(u)
    mdot = area * psi(c.p_up_pa, c.p_down_pa, v.discharge_coefficient, c.temperature_k)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w") as fh:
        fh.write(f"{LOOKUP_HEADER}: discharge_coefficient={v.discharge_coefficient:.6g} "
                 f"p_up_pa={c.p_up_pa:g} p_down_pa={c.p_down_pa:g} temperature_k={c.temperature_k:g} "
                 f'source="{Path(fit.table.path).name}" model="{v.model}"\n')
        fh.write("voltage_v,spool_position_m,area_m2,cf_area_m2,mass_flow_kg_s\n")
        for row in zip(u, spool, area, area * v.discharge_coefficient, mdot):
            fh.write(",".join(f"{x:.9g}" for x in row) + "\n")
    return out


def plot_fit(fit: FitResult, path: str | Path) -> Path:
    """Calculated vs measured flow like Fig. 2-12, ch. II, with residuals below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    l_min = 60_000.0
    t = fit.table
    u = t.voltage_v
    dense = np.linspace(u.min(), u.max(), 400)
    fig, (ax, axr) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True, gridspec_kw={"height_ratios": [3, 1.3]})
    ax.plot(u, t.measured_flow_m3_s * l_min, "ko", ms=4, label="measured")
    if t.paper_calc_flow_m3_s is not None:
        ax.plot(u, t.paper_calc_flow_m3_s * l_min, "s", mfc="none", color="tab:gray", ms=4,
                label=f"paper's calculated column (RMS {fit.paper_rms_m3_s * l_min:.2f} l/min)")
    ax.plot(dense, model_flow_m3_s(dense, fit.nominal_valve, fit.conditions) * l_min, "--", color="tab:blue",
            label=f"nominal model, Cf = {fit.nominal['cf']:.4f} (RMS {fit.nominal_rms_m3_s * l_min:.2f} l/min)")
    cf = fit.parameters[0].value
    ax.plot(dense, model_flow_m3_s(dense, fit.fitted_valve, fit.conditions) * l_min, "-", color="tab:red",
            label=f"fitted model, Cf = {cf:.4f} (RMS {fit.residual_rms_m3_s * l_min:.2f} l/min)")
    ax.set_ylabel("volumetric flow [l/min]")
    ax.set_title(f"{fit.fitted_valve.model}: calculated and measured flow (cf. Fig. 2-12)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    measured = t.measured_flow_m3_s
    if t.paper_calc_flow_m3_s is not None:
        axr.plot(u, (t.paper_calc_flow_m3_s - measured) * l_min, "s", mfc="none", color="tab:gray", ms=4)
    axr.plot(u, (model_flow_m3_s(u, fit.nominal_valve, fit.conditions) - measured) * l_min, "x", color="tab:blue")
    axr.plot(u, (model_flow_m3_s(u, fit.fitted_valve, fit.conditions) - measured) * l_min, "o", color="tab:red", ms=3)
    axr.axhline(0.0, color="k", lw=0.8)
    axr.set_xlabel("command voltage [V]")
    axr.set_ylabel("calc - meas [l/min]")
    axr.grid(alpha=0.3)
    fig.tight_layout()
    from ..analyze.plot import save_figure

    return save_figure(fig, path, "--plot", dpi=120)
