"""`pneumactl paper`: every claim quotes the dissertation where it says so, `check` measures
each with our law and the paper's literal law, docs/fidelity.md is what `check` generates,
and `analyze` says which estimates converged."""

import json
import math
import re

import numpy as np
import pytest
from conftest import REPO

from pneumactl.analyze.metrics import estimate_convergence
from pneumactl.paper.check import fidelity_markdown
from pneumactl.paper.claims import CLAIMS
from pneumactl.rig.recipe import load_rig

PAPER_LINES = (REPO.parent / "shared" / "seed" / "000_096ca488be852ccf.txt")


@pytest.mark.skipif(not PAPER_LINES.exists(), reason="the dissertation text is not beside the repository")
@pytest.mark.parametrize("claim", [c for c in CLAIMS if c.paper_value is not None], ids=lambda c: c.id)
def test_each_claimed_number_is_on_its_line_of_the_dissertation(claim):
    line = PAPER_LINES.read_text(encoding="utf-8").splitlines()[claim.line - 1]
    number = f"{abs(claim.paper_value):g}"
    assert number in line, f"{claim.id}: {number} not on line {claim.line}: {line[:200]}"


@pytest.fixture(scope="module")
def checked(tmp_path_factory):
    from typer.testing import CliRunner

    from pneumactl.cli.main import app

    result = CliRunner().invoke(app, ["paper", "check", "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_check_measures_every_claim_with_both_laws(checked):
    rows = {r["id"]: r for r in checked["rows"]}
    assert set(rows) == {c.id for c in CLAIMS}
    for c in CLAIMS:
        assert set(rows[c.id]["laws"]) == set(c.laws)
        for law, x in rows[c.id]["laws"].items():
            assert math.isfinite(x["value"]), (c.id, law)
            assert x["verdict"] == c.verdict(x["value"])
    # position claims are measured with the paper's literal law too, whatever it shows
    assert {"pneumactl", "paper"} == set(rows["fig2-6.error"]["laws"])
    # the two laws are different laws: the literal one has no rest band, so its plateau error differs
    assert rows["fig2-6.error"]["laws"]["paper"]["value"] != rows["fig2-6.error"]["laws"]["pneumactl"]["value"]


def test_table_rows_are_the_package_against_the_paper(checked):
    rows = {r["id"]: r for r in checked["rows"]}
    assert rows["table2-1.c2"]["laws"]["pneumactl"]["verdict"] == "meets"
    assert rows["table2-2.cf"]["laws"]["pneumactl"]["verdict"] == "meets"  # 0.2950 against 0.2939
    # Eq. 35 with the nominal Cf, against the measured column: no worse than the paper's own column
    assert rows["table2-2.rms"]["laws"]["pneumactl"]["value"] <= rows["table2-2.paper-rms"]["laws"]["pneumactl"]["value"]


# docs/fidelity.md against a fresh check on another machine. The kernels compile for x86-64-v3 wherever the
# host has it (`pneumactl._jit._portable_target`), but the math library below them may still round differently
# at 1e-16, and runs whose dynamics amplify that end elsewhere: impact-40n's undamped contact rings (its valve
# swing was 0.857016 against 0.85672 before the kernels were pinned), and a stick-slip rest makes step-20mm's
# steady-state error with the ideal spool 0.137939 on a znver3 host, 0.032959 on the machine that made the doc.
# So each number may differ by CPU_ROUNDING_REL, and of a claim's "why" line (the plant differences undone one
# at a time, each a separate run of such dynamics) only the claim and its own value are compared.
CPU_ROUNDING_REL = 2e-3
_NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")
_WHY = re.compile(r"^(- `[^`]+` \([^)]*\)): ")


def _same_but_rounding(committed: str, generated: str) -> list[str]:
    """The lines of the two docs that differ in more than their numbers' last digits (a "why"
    line: in more than its claim and value)."""
    a, b = committed.splitlines(), generated.splitlines()
    if len(a) != len(b):
        return [f"{len(a)} lines committed, {len(b)} generated"]
    bad = []
    for x, y in zip(a, b):
        if x == y:
            continue
        wx, wy = _WHY.match(x), _WHY.match(y)
        if wx and wy:
            x, y = wx.group(1), wy.group(1)
        nx, ny = _NUMBER.findall(x), _NUMBER.findall(y)
        same_text = _NUMBER.sub("#", x) == _NUMBER.sub("#", y) and len(nx) == len(ny)
        if not same_text or not all(math.isclose(float(u), float(v), rel_tol=CPU_ROUNDING_REL, abs_tol=1e-12)
                                    for u, v in zip(nx, ny)):
            bad.append(f"committed: {x[:300]}\ngenerated: {y[:300]}")
    return bad


def test_fidelity_doc_is_generated_from_check(checked):
    committed = (REPO / "docs" / "fidelity.md").read_text()
    differ = _same_but_rounding(committed, fidelity_markdown(checked))
    assert not differ, ("regenerate: pneumactl paper check --json | python -m pneumactl.paper.fidelity > "
                        "docs/fidelity.md\n" + "\n".join(differ[:5]))


def test_the_doc_comparison_tolerates_rounding_only():
    row = "| `fig3-8.swing-left` | Fig. 3-8 | swing | — | — | 0.85672 (reported) | — | impact-40n |"
    assert _same_but_rounding(row, row.replace("0.85672", "0.857016")) == []
    assert _same_but_rounding(row, row.replace("0.85672", "0.87")) != []  # a value that moved
    assert _same_but_rounding(row, row.replace("reported", "meets")) != []  # a verdict that changed
    assert _same_but_rounding(row, row.replace("Fig. 3-8", "Fig. 3-9")) != []  # (a number in the text)
    why = "- `fig2-5.error` (0.100098 against 0.1): meets with no Stribeck friction (0.08911) alone. Undone: a 0.0329."
    assert _same_but_rounding(why, why.replace("0.0329", "0.1379").replace(" alone", " or a (0.1379) alone")) == []
    assert _same_but_rounding(why, why.replace("0.100098", "0.12")) != []  # the claim's own value moved


def test_paper_list_and_unknown_claims(runner, app):
    out = runner.invoke(app, ["paper", "list", "--json"])
    assert out.exit_code == 0 and len(json.loads(out.stdout)["claims"]) == len(CLAIMS)
    bad = runner.invoke(app, ["paper", "check", "fig9-9"])
    assert bad.exit_code == 2 and "no claim" in bad.stderr


def test_a_drifting_estimate_is_not_converged():
    t = np.arange(0.0, 10.0, 1e-3)
    settled = 4.0 * (1 - np.exp(-t / 0.5))
    drifting = 0.2 * t
    s = estimate_convergence(t, settled, "f_cpos_hat_n")
    d = estimate_convergence(t, drifting, "f_v_hat_n_s_m")
    assert s.converged is True and s.time_to_band_s == pytest.approx(0.5 * math.log(20), abs=0.01)
    assert d.converged is False and math.isnan(d.time_to_band_s) and d.drift_per_s == pytest.approx(0.2, rel=0.01)
    # a periodic reference: compared period against period, so a steady oscillation has converged
    wave = 3.0 + 0.5 * np.sin(2 * math.pi * t / 2.0)
    assert estimate_convergence(t, wave, "x", period_s=2.0).converged is True
    assert estimate_convergence(t[:3000], wave[:3000], "x", period_s=2.0).converged is None  # 3 s < 2 periods


def test_analyze_reports_estimates_against_the_simulated_plant(runner, app):
    rep = json.loads(runner.invoke(app, ["analyze", str(REPO / "sample_logs/mrac-sine-1hz.mcap"), "--json"]).stdout)
    e = rep["chapter2"]["estimates"]["f_v_hat_n_s_m"]
    viscous = load_rig("festo-slt16").friction.viscous_n_s_m
    assert e["plant_value"] == viscous and e["error_against_plant"] == pytest.approx(e["final_value"] - viscous)
    assert e["converged"] in (True, False)


def test_check_plots_one_png_per_scenario_in_the_papers_panels(runner, app, tmp_path):
    result = runner.invoke(app, ["paper", "check", "fig2-3.1hz", "fig2-6.rise", "--plot", str(tmp_path / "figs"),
                                 "--duration", "4"])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == ["force-1hz.png", "step-60mm.png"]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in (tmp_path / "figs").iterdir())


def test_the_energetic_hoppers_meet_the_papers_periods_with_our_law(checked):
    """ch. IV Figs. 4-6 ... 4-8 (simulated T_hop, T_air; lines 1410-1420) within the issue's 0.03 s /
    0.04 s (a T_air miss on the non-model plant explained by one of its differences alone),
    hop-to-hop spread under 3 %, no bounce; the solenoid hopper (Figs. 4-13 ... 4-15, lines
    1522-1539) hops at a steady median T_hop within 15 % of the designed 0.35 / 0.4 / 0.45 s;
    Fig. 4-21's 40 mm within 10 % (line 1618)."""
    rows = {r["id"]: r["laws"] for r in checked["rows"]}
    for fig in ("fig4-6", "fig4-7", "fig4-8"):
        assert rows[f"{fig}.t_hop"]["pneumactl"]["verdict"] == "meets", fig
        t_air = rows[f"{fig}.t_air"]["pneumactl"]
        # on the non-model plant a miss must be explained by undoing one of its differences alone
        assert t_air["verdict"] == "meets" or t_air["why"].startswith("meets with "), fig
    for fig, designed in (("fig4-13", 0.35), ("fig4-14", 0.40), ("fig4-15", 0.45)):
        assert abs(rows[f"{fig}.t_hop"]["pneumactl"]["value"] - designed) <= 0.15 * designed, fig
    for fig in ("fig4-6", "fig4-7", "fig4-8"):
        assert rows[f"{fig}.spread"]["pneumactl"]["value"] < 3.0, fig
        assert rows[f"{fig}.bounces"]["pneumactl"]["value"] == 0.0, fig
    assert rows["fig4-21.amplitude"]["pneumactl"]["verdict"] == "meets"
    # the paper's literal law (filtered x'', charging b at touchdown) is measured too, whatever it shows
    assert all("paper" in rows[f"{fig}.t_hop"] for fig in ("fig4-6", "fig4-13"))


def test_every_miss_of_our_law_is_measured_with_each_plant_difference_undone(checked):
    """Issue 21: a claim our law misses is run again with each difference of its rig's plant from
    the law's model undone alone; the row says which (if any) lets it meet, as measured."""
    from pneumactl.rig.differences import ablations
    from pneumactl.rig.recipe import load_rig
    from pneumactl.sim.scenario import load_scenario

    missed = [r for r in checked["rows"] if r["laws"].get("pneumactl", {}).get("verdict") == "misses"]
    assert missed  # (the non-model plants make some claims miss: nothing is tuned to pass)
    for r in missed:
        ours = r["laws"]["pneumactl"]
        assert set(ours["without"]) == set(ablations(load_rig(load_scenario(r["scenario"]).rig))), r["id"]
        assert all(math.isfinite(v) for v in ours["without"].values()), r["id"]
        assert ours["why"].startswith("meets with ") or ours["why"].startswith("no single difference"), r["id"]


def test_the_oscillators_chamber_a_law_only_charges_as_ch4_a1_says():
    """Fig. 4-22 (line 1625): chamber a's law runs only for positive mass flow. The measure sees
    exhausting when the setting is off, and none when it is on."""
    from pneumactl.paper.check import _simulate
    from pneumactl.paper.claims import oscillator_flow_share
    from pneumactl.rig.recipe import load_rig
    from pneumactl.sim.engine import build, simulate
    from pneumactl.sim.scenario import load_scenario

    exhaust = oscillator_flow_share("exhaust")
    assert exhaust(_simulate("oscillator-450kpa", "pneumactl", 3.0)) == 0.0
    sc = load_scenario("oscillator-450kpa", ["scenario.duration_s=3", "controller.charge_a_only=false"])
    assert exhaust(simulate(build(sc, load_rig(sc.rig)))) > 1.0


def test_stance_and_flight_of_steady_hops_split_the_steady_window():
    """The phases the 'during contact only' claims compare never overlap, cover the steady hops
    from the fourth lift-off, and in flight the foot is off the ground (above the foot sensor's
    reading in stance)."""
    import numpy as np

    from pneumactl.paper.check import _simulate
    from pneumactl.paper.claims import _hops, _steady_phases

    res = _simulate("hop-case-2", "pneumactl", None)
    t, stance, flight = _steady_phases(res)
    assert not (stance & flight).any() and stance.sum() > 100 and flight.sum() > 100
    hops = _hops(res)["hops"]
    assert t[(stance | flight)].min() >= hops[3]["t_liftoff_s"]
    y = res.column("/rig/state", "y_m")
    assert np.median(y[flight]) > np.median(y[stance]) + 0.005


def test_a_claims_disturbance_reaches_the_plant_alone_and_runs_apart():
    """Fig. 4-21's pinched rod is a run of its own with 5 N more Coulomb friction each way on the
    plant; the law is told nothing of it."""
    from pneumactl.paper.check import _simulate, check
    from pneumactl.paper.claims import PINCHED_FINGERS, find

    pinched = _simulate("oscillator-450kpa", "pneumactl", 2.0, list(PINCHED_FINGERS))
    plain = _simulate("oscillator-450kpa", "pneumactl", 2.0)
    assert pinched.setup.rig.plant_friction.coulomb_pos_n == plain.setup.rig.plant_friction.coulomb_pos_n + 5.0
    assert pinched.setup.rig.friction == plain.setup.rig.friction  # what the law knows
    rows = {r["id"]: r for r in check(find(["fig4-21.period", "fig4-21.pinched-period"]), duration_s=4.0)}
    assert rows["fig4-21.pinched-period"]["disturbance"] == list(PINCHED_FINGERS)
    assert rows["fig4-21.period"]["laws"]["pneumactl"]["value"] != rows["fig4-21.pinched-period"]["laws"]["pneumactl"]["value"]


def test_the_peak_trend_compares_the_three_target_inertias_in_order(checked):
    """fig3-17.peak-trend takes the m = 1 and 0.5 kg runs beside its own m = 2 kg one: its value is
    the smaller of the two rises of the peak rows, lightest to heaviest, for each law."""
    rows = {r["id"]: r for r in checked["rows"]}
    assert rows["fig3-17.peak-trend"]["compares"] == ["impedance-contact-m1", "impedance-contact-m0.5"]
    for law, x in rows["fig3-17.peak-trend"]["laws"].items():
        p05, p1, p2 = (rows[f"{fig}.peak"]["laws"][law]["value"] for fig in ("fig3-15", "fig3-16", "fig3-17"))
        assert x["value"] == pytest.approx(min(p1 / p05, p2 / p1), rel=1e-12)
