"""The shipped sample logs follow the contract and finished cleanly."""

from pathlib import Path

import pytest
from mcap.reader import make_reader

from pneumactl.cli.scenarios import CHAPTER_II
from pneumactl.log import schemas

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"


@pytest.mark.parametrize("name", list(CHAPTER_II))
def test_sample_log(name):
    controller = "force-smc" if name.startswith("force") else "mrac"
    path = SAMPLES / f"{controller}-{name}.mcap"
    with path.open("rb") as f:
        reader = make_reader(f)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        f.seek(0)
        summary = make_reader(f).get_summary()
    assert meta[schemas.RUN_METADATA]["scenario"] == name
    assert meta[schemas.RUN_END_METADATA]["exit_status"] == "success"
    topics = {c.topic for c in summary.channels.values()}
    assert {schemas.STATE_TOPIC, schemas.REFERENCE_TOPIC, schemas.COMMAND_TOPIC, schemas.ESTIMATE_TOPIC,
            schemas.TRUTH_TOPIC, schemas.EVENTS_TOPIC} <= topics
    n = int(meta[schemas.RUN_END_METADATA]["samples"])
    state = next(c.id for c in summary.channels.values() if c.topic == schemas.STATE_TOPIC)
    assert summary.statistics.channel_message_counts[state] == n == round(CHAPTER_II[name] * 1000)
