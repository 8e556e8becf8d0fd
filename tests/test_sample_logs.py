"""The shipped sample logs follow the contract and finished cleanly."""

from pathlib import Path

import pytest
from mcap.reader import make_reader

from pneumactl.cli.scenarios import CHAPTER_III, CHAPTER_IV
from pneumactl.cli.scenarios import SAMPLES as DURATIONS
from pneumactl.log import schemas

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"


def _controller(name: str) -> str:
    from pneumactl.sim.scenario import load_scenario

    return load_scenario(name).controller


@pytest.mark.parametrize("name", list(DURATIONS))
def test_sample_log(name):
    path = SAMPLES / f"{_controller(name)}-{name}.mcap"
    with path.open("rb") as f:
        reader = make_reader(f)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        f.seek(0)
        summary = make_reader(f).get_summary()
    assert meta[schemas.RUN_METADATA]["scenario"] == name
    assert meta[schemas.RUN_END_METADATA]["exit_status"] == "success"
    topics = {c.topic for c in summary.channels.values()}
    assert {schemas.STATE_TOPIC, schemas.COMMAND_TOPIC, schemas.ESTIMATE_TOPIC, schemas.TRUTH_TOPIC,
            schemas.EVENTS_TOPIC} <= topics
    assert (schemas.REFERENCE_TOPIC in topics) == (_controller(name) != "hop-raibert")  # the baseline has no reference
    n = int(meta[schemas.RUN_END_METADATA]["samples"])
    state = next(c.id for c in summary.channels.values() if c.topic == schemas.STATE_TOPIC)
    assert summary.statistics.channel_message_counts[state] == n == round(DURATIONS[name] * 1000)


@pytest.mark.parametrize("name", list(CHAPTER_IV))
def test_chapter4_samples_report_their_hops_or_cycles(name):
    from pneumactl.analyze.log_report import NEEDED_COLUMNS, analyze
    from pneumactl.log.reader import read_log

    rep = analyze(read_log(SAMPLES / f"{_controller(name)}-{name}.mcap", columns=NEEDED_COLUMNS))
    if name.startswith("oscillator"):
        assert rep["oscillation"]["count"] >= 5 and rep["oscillation"]["air_per_cycle_g"] > 0
    else:
        assert rep["hopping"]["count"] >= 5 and rep["hopping"]["air_per_hop_g"] > 0


@pytest.mark.parametrize("name", list(CHAPTER_III))
def test_chapter3_samples_report_their_contact_passivity_and_pressures(name):
    from pneumactl.analyze.log_report import NEEDED_COLUMNS, analyze
    from pneumactl.log.reader import read_log

    rep = analyze(read_log(SAMPLES / f"{_controller(name)}-{name}.mcap", columns=NEEDED_COLUMNS))
    if name.startswith("impact"):
        assert rep["contact"]["count"] == 1 and rep["passivity"]["two_port_above_bound"]
    elif name.startswith("impedance-contact"):
        assert rep["contact"]["count"] == 1 and set(rep["pressure_tracking"]) == {"a", "b"}
    else:  # free space: no contact; the pressure loops' report
        assert "contact" not in rep and rep["pressure_tracking"]["a"]["rms_error_pa"] < 20e3
