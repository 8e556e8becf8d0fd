"""Foxglove and PlotJuggler layouts: every series a layout names is a field of a log of that rig,
and every panel has data in it (read with the mcap library, not pneumactl's reader)."""

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader
from test_run_live import VirtualClock, tolerant_rig

from pneumactl.log import layouts, schemas
from pneumactl.log.schemas import fields_from_ros2msg

SAMPLES = sorted((Path(__file__).parent.parent / "sample_logs").glob("*.mcap"))
VIEWERS = {"foxglove": layouts.foxglove_series, "plotjuggler": layouts.plotjuggler_series}


def _log_fields(path: Path) -> tuple[dict[str, dict], dict[str, str]]:
    """topic -> {field: messages of the channel}, and the run's metadata, as the mcap library reads them."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        run = next(m.metadata for m in reader.iter_metadata() if m.name == schemas.RUN_METADATA)
    counts = summary.statistics.channel_message_counts
    out = {}
    for cid, ch in summary.channels.items():
        names = fields_from_ros2msg(summary.schemas[ch.schema_id].data.decode()) or ()
        out[ch.topic] = {f: counts.get(cid, 0) for f in names}
    return out, run


def _check(text: str, viewer: str, fields: dict[str, dict]) -> set:
    named = VIEWERS[viewer](text)
    assert named, "the layout plots nothing"
    missing = {(t, f) for t, f in named if f not in fields.get(t, {})}
    assert not missing, f"named but not in the log: {sorted(missing)}"
    empty = {(t, f) for t, f in named if fields[t][f] == 0}
    assert not empty, f"no data in the log for {sorted(empty)}"
    return named


@pytest.mark.parametrize("viewer", VIEWERS)
@pytest.mark.parametrize("log", SAMPLES, ids=lambda p: p.stem)
def test_a_rigs_sim_layout_names_only_what_its_logs_hold(runner, app, log, viewer):
    fields, run = _log_fields(log)
    result = runner.invoke(app, ["layout", viewer, run["rig"], "--controller", run["controller"], "--scenario",
                                 run["scenario"], "--for", "sim",
                                 *(["--from", str(log.parent / "teach-teach-peg.mcap")] if run["controller"] == "playback"
                                   else [])])
    assert result.exit_code == 0, result.output
    named = _check(result.stdout, viewer, fields)
    # every measured channel of the rig is on some panel: positions, pressures, forces, each valve's command
    state = {f for f in fields[schemas.STATE_TOPIC] if f != "t_s" and not f.endswith("_m_s2")}
    assert state <= {f for t, f in named if t == schemas.STATE_TOPIC}
    commands = {f for f in fields.get(schemas.COMMAND_TOPIC, ()) if f.endswith("_v") or layouts.unit_suffix(f) == ""}
    assert commands <= {f for t, f in named if t == schemas.COMMAND_TOPIC}
    # the layout made from the log itself names the same series
    from_log = runner.invoke(app, ["layout", viewer, str(log)])
    assert from_log.exit_code == 0, from_log.output
    assert VIEWERS[viewer](from_log.stdout) == named


def test_foxglove_layout_has_the_log_panel_and_a_mosaic_of_its_panels(runner, app):
    doc = json.loads(runner.invoke(app, ["layout", "foxglove", "festo-slt16"]).stdout)
    kinds = {pid.split("!")[0] for pid in doc["configById"]}
    assert {"Plot", "Tab", "RosOut"} <= kinds
    log_panel = next(c for pid, c in doc["configById"].items() if pid.startswith("RosOut"))
    assert log_panel["topicToRender"] == schemas.EVENTS_TOPIC

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    in_tabs = {t["layout"] for c in doc["configById"].values() for t in c.get("tabs", ())}
    # every panel is placed once: in the mosaic or in a tab
    assert sorted(leaves(doc["layout"]) + sorted(in_tabs)) == sorted(doc["configById"])


@pytest.mark.parametrize("viewer", VIEWERS)
def test_a_rigs_run_layout_names_only_what_a_live_log_holds(tmp_path, runner, app, viewer):
    from pneumactl.control.registry import controller_spec
    from pneumactl.hw.pacing import SleepSpinPacer
    from pneumactl.hw.sim import SimDriver
    from pneumactl.rig.recipe import load_rig
    from pneumactl.run.loop import StopRequest, run_live
    from pneumactl.sim.scenario import load_scenario

    rig_path = tolerant_rig(tmp_path)
    rig, sc = load_rig(rig_path), load_scenario("step-60mm", [])
    law = controller_spec(sc.controller).build(rig, sc.controller_settings, sc.reference)
    clock = VirtualClock()
    driver = SimDriver(rig, x0_m=law.reference_at(0.0), seed=1, clock=clock,
                       pacer=SleepSpinPacer(clock=clock, sleep=clock.sleep))
    run_live(rig, sc, law, driver, tmp_path / "live.mcap", 0.3, StopRequest(), clock=clock)
    fields, _ = _log_fields(tmp_path / "live.mcap")
    result = runner.invoke(app, ["layout", viewer, str(rig_path)])
    assert result.exit_code == 0, result.output
    named = _check(result.stdout, viewer, fields)
    assert {f for f in schemas_timing() if f != "t_s"} <= {f for t, f in named if t == schemas.TIMING_TOPIC}


def schemas_timing():
    from pneumactl.run.loop import TIMING_FIELDS

    return TIMING_FIELDS


def test_layout_refuses_to_overwrite_and_a_controller_for_a_log(runner, app, tmp_path):
    out = tmp_path / "slt16.json"
    assert runner.invoke(app, ["layout", "foxglove", "festo-slt16", "-o", str(out)]).exit_code == 0
    again = runner.invoke(app, ["layout", "foxglove", "festo-slt16", "-o", str(out)])
    assert again.exit_code == 2 and "--force" in again.output
    assert runner.invoke(app, ["layout", "foxglove", "festo-slt16", "-o", str(out), "--force"]).exit_code == 0
    both = runner.invoke(app, ["layout", "plotjuggler", str(SAMPLES[0]), "--controller", "mrac"])
    assert both.exit_code == 2 and "a log's channels are its own" in both.output
    playback = runner.invoke(app, ["layout", "foxglove", "festo-2dof-arm", "--controller", "playback"])
    assert playback.exit_code == 2 and "--from TEACH.mcap" in playback.output
    bad = runner.invoke(app, ["layout", "foxglove", "festo-slt16", "--for", "bench"])
    assert bad.exit_code == 2 and "--for bench" in bad.output
