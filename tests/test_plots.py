"""What a person reads on a plot: every axis labelled with its unit, one legend entry per series
(the log's name only when several logs share a panel), on/off valve states each visible."""

from pathlib import Path

import pytest

from pneumactl.analyze import plot as plot_module
from pneumactl.log.reader import read_log

SAMPLES = Path(__file__).parent.parent / "sample_logs"


@pytest.fixture
def figures(monkeypatch):
    """The figures plot_logs draws, kept open instead of written."""
    kept = []

    def keep(fig, path, option, dpi=110):
        kept.append(fig)
        return Path(path)

    monkeypatch.setattr(plot_module, "save_figure", keep)
    yield kept
    import matplotlib.pyplot as plt

    for fig in kept:
        plt.close(fig)


def _legend(ax) -> list[str]:
    legend = ax.get_legend()
    return [t.get_text() for t in legend.get_texts()] if legend else []


@pytest.mark.parametrize("name", ["hop-solenoid-hop-solenoid-case-2", "passive-force-impact-40n", "mrac-step-60mm",
                                  "teach-teach-peg"])
def test_one_log_axes_carry_units_and_legends_no_file_names(figures, name):
    plot_module.plot_logs([read_log(SAMPLES / f"{name}.mcap")], "x.png")
    (fig,) = figures
    for ax in fig.axes:
        label = ax.get_ylabel()
        assert label and ("[" in label or label in plot_module.ESTIMATE_LABELS.values()), label
        entries = _legend(ax)
        assert len(entries) == len(set(entries)), entries
        assert not any(".mcap" in e for e in entries), entries
    assert fig.axes[-1].get_xlabel() == "time [s]"


def test_two_logs_name_their_series(figures):
    logs = [read_log(SAMPLES / f"{n}.mcap") for n in ("hop-energetic-hop-case-2", "hop-raibert-hop-raibert-case-2")]
    plot_module.plot_logs(logs, "x.png")
    entries = [e for ax in figures[0].axes for e in _legend(ax)]
    assert any("hop-energetic-hop-case-2.mcap" in e for e in entries)
    assert any("hop-raibert-hop-raibert-case-2.mcap" in e for e in entries)


def test_solenoid_states_are_stacked_so_each_shows(figures):
    plot_module.plot_logs([read_log(SAMPLES / "hop-solenoid-hop-solenoid-case-2.mcap")], "x.png")
    (ax,) = [a for a in figures[0].axes if a.get_ylabel().startswith("valve command")]
    lines = {line.get_label(): line.get_ydata() for line in ax.get_lines()}
    s_a, s_b = lines["s_a + 2.5"], lines["s_b"]  # found by role from the run metadata
    assert min(s_a) > max(s_b)  # s_a's lowest state sits above s_b's highest: neither hides the other


def test_valves_are_found_by_role_not_by_name(runner, app, tmp_path, figures):
    """festo-slt20 with its 4-way valve named v1 instead of main: the open-loop run still gets its
    passivity section (Lemma 2: the valve is not passive) and its valve panel."""
    from conftest import REPO

    text = (REPO / "recipes" / "rigs" / "festo-slt20.toml").read_text()
    assert 'name = "main"' in text
    rig = tmp_path / "slt20-v1.toml"
    rig.write_text(text.replace('name = "main"', 'name = "v1"', 1))
    log = tmp_path / "open.mcap"
    sim = runner.invoke(app, ["sim", "open-loop", "--rig", str(rig), "--scenario", "valve-steps",
                              "--set", "scenario.duration_s=1", "-o", str(log), "--json"])
    assert sim.exit_code == 0, sim.output
    import json

    assert "passivity" in json.loads(sim.stdout) and "note" in json.loads(sim.stdout)["passivity"]
    from pneumactl.analyze.log_report import NEEDED_COLUMNS

    read = read_log(log, columns=plot_module.PLOT_COLUMNS)
    assert "u_v1_v" in read.channels["/controller/command"].fields
    assert "u_v1_v" in read_log(log, columns=NEEDED_COLUMNS).channels["/controller/command"].fields
