"""What a person reads: units stay in help and tables, nothing prints as `nan` or a sentinel,
a closed pipe is a normal end, a first compile says so (issue 12, "Output a user reads")."""

import os
import re
import subprocess
import sys
import textwrap

import pytest
from conftest import REPO

SAMPLES = REPO / "sample_logs"
WIDE = {"COLUMNS": "250"}
BRACKET = re.compile(r"\[[^\]\s]{1,12}\]")  # [s], [ms], [kPa], [l/min], [daq] ...


def _all_commands(group, path=()):
    yield path, group
    if hasattr(group, "commands"):  # a group (typer ships its own copy of click)
        for name, cmd in group.commands.items():
            yield from _all_commands(cmd, (*path, name))


def test_every_help_keeps_its_bracketed_units(runner, app):
    import typer

    root = typer.main.get_command(app)
    checked = 0
    for path, cmd in _all_commands(root):
        result = runner.invoke(app, [*path, "--help"], env=WIDE)
        assert result.exit_code == 0, path
        shown = " ".join(result.stdout.split())
        texts = [cmd.help or ""] + [getattr(p, "help", None) or "" for p in cmd.params]
        for text in texts:
            for unit in BRACKET.findall(text):
                checked += 1
                assert unit in shown, f"{' '.join(path)} --help lost {unit}"
    assert checked >= 10  # the units of --thop, --duration, --mass ... were all looked at


def test_report_tables_keep_their_units(runner, app):
    out = runner.invoke(app, ["analyze", str(SAMPLES / "mrac-step-20mm.mcap")], env=WIDE).stdout
    for header in ("t [s]", "rise 10-90 % [ms]", "overshoot [%]", "settling 2 % [s]", "steady-state error [mm]",
                   "within 5 % from [s]"):
        assert header in out
    assert "nan" not in out and "None" not in out


def test_a_recipe_value_with_brackets_is_printed_as_written(runner, app, tmp_path):
    src = (REPO / "recipes/rigs/festo-slt16.toml").read_text()
    rig = tmp_path / "bracket.toml"
    rig.write_text(src.replace('title = "', 'title = "[bold]not a style[/bold] [mm] ', 1))
    out = runner.invoke(app, ["rigs", "show", str(rig)], env=WIDE).stdout
    assert "[bold]not a style[/bold] [mm]" in out


def test_rigs_show_prints_unit_symbols_not_suffixes(runner, app):
    out = runner.invoke(app, ["rigs", "show", "festo-slt16"], env=WIDE).stdout
    units = {line.split("│")[3].strip() for line in out.splitlines() if line.count("│") == 5}
    assert {"Pa", "N", "Hz", "K", "N s/m", "m³"} <= units
    assert not units & {"pa", "n", "hz", "k", "n_s_m", "m3"}


def test_comparison_is_in_the_units_of_the_per_run_tables(runner, app):
    logs = [str(SAMPLES / "mrac-step-20mm.mcap"), str(SAMPLES / "mrac-step-60mm.mcap")]
    out = runner.invoke(app, ["analyze", *logs], env=WIDE).stdout
    assert "mean_rise_time [ms]" in out and "max_steady_state_error_upper [mm]" in out
    row = next(line for line in out.splitlines() if "mean_rise_time [ms]" in line)
    rise_ms = float(row.split("│")[2])
    assert 100 < rise_ms < 1000  # milliseconds, as in the Steps table (0.35 s there)


def test_unknown_late_cycles_print_as_not_recorded(runner, app, tmp_path):
    from pneumactl.log.writer import RunLogWriter

    path = tmp_path / "died.mcap"
    w = RunLogWriter(path, {"controller": "mrac", "rig": "festo-slt16", "scenario": "x", "driver": "sim"}, {})
    w.close({"exit_status": "fail", "reason": "the run process died; log closed by its writer",
             "samples": None, "late_cycles": None})
    out = runner.invoke(app, ["analyze", str(path)], env=WIDE).stdout
    assert "late cycles not recorded" in out and "late cycles -1" not in out and "None" not in out


@pytest.mark.parametrize("args", [
    ["analyze", str(SAMPLES / "mrac-step-20mm.mcap")],
    ["analyze", str(SAMPLES / "mrac-step-20mm.mcap"), "--json"],
    ["rigs", "show", "festo-slt16"],
    ["--help"],
])
def test_a_closed_pipe_is_a_quiet_normal_end(args):
    proc = subprocess.Popen([sys.executable, "-m", "pneumactl", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=REPO)
    proc.stdout.read(20)
    proc.stdout.close()  # what `| head -c 20` does
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0 and err == ""


def test_the_first_compile_says_so_once(tmp_path):
    code = textwrap.dedent("""
        from pneumactl._jit import njit

        @njit(cache=True)
        def add_one(x):
            return x + 1

        @njit(cache=True)
        def add_two(x):
            return x + 2

        print(add_one(1) + add_two(1))
    """)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    script = tmp_path / "kernels.py"
    script.write_text(code)
    first = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, cwd=REPO)
    again = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, cwd=REPO)
    assert first.stdout.strip() == again.stdout.strip() == "5"
    assert first.stderr.count("compiling the simulation kernels") == 1  # two kernels, one line
    assert again.stderr == ""  # loaded from the cache: silent


def test_sim_progress_without_a_terminal_is_a_plain_line(monkeypatch, capsys):
    from pneumactl.cli import common

    clock = iter([0.0, 0.5, 1.2, 2.0, 7.0, 7.5])
    monkeypatch.setattr(common.time, "perf_counter", lambda: next(clock))
    # sim's progress: after a second, in percent (t0 = 0.0; stderr is captured, not a TTY)
    progress = common.ProgressBar("mrac step-60mm", 0, after_s=1.0, percent=True)
    for done in (10, 20, 30, 70, 80):
        progress.update(done, total=100)
    progress.stop()
    lines = capsys.readouterr().err.splitlines()
    assert lines == ["pneumactl: mrac step-60mm: 20 % after 1 s", "pneumactl: mrac step-60mm: 70 % after 7 s"]
