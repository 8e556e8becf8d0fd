"""The fuzz campaign (issue 12): hostile option values, recipe values, paths and damaged logs.

Whatever comes in, no command ends in `internal error` or a traceback, and no damaged log reads
as complete. Each property runs PNEUMACTL_FUZZ_EXAMPLES examples (default 40: about a minute in
all); set it higher for a longer campaign, e.g. PNEUMACTL_FUZZ_EXAMPLES=2000. The number of
cases run is printed at the end of the test session.
"""

import json
import os
import re
import tempfile
from pathlib import Path

import pytest
from conftest import FUZZ_CASES, REPO
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

EXAMPLES = int(os.environ.get("PNEUMACTL_FUZZ_EXAMPLES", "40"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=not os.environ.get("PNEUMACTL_FUZZ_RANDOM"),
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
SAMPLE = REPO / "sample_logs" / "mrac-step-20mm.mcap"
SLT16 = (REPO / "recipes/rigs/festo-slt16.toml").read_text()
WORK = Path(tempfile.mkdtemp(prefix="pneumactl-fuzz-"))


@pytest.fixture(autouse=True, scope="module")
def _in_the_work_folder():
    """`-o ""` is `-o .`, the current folder: the campaign's logs go to its own folder, not the checkout."""
    before = os.getcwd()
    os.chdir(WORK)
    yield
    os.chdir(before)

# numbers a hostile user types: nan, inf, signed zeros, huge, tiny, denormal, plain
NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e300, -1e300, 1.7976931348623157e308, 0.5, 1.0, -1.0]),
    st.integers(min_value=-10**30, max_value=10**30),
)
TEXT = st.text(alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12)
VALUES = st.one_of(NUMBERS.map(repr), NUMBERS.map(str), TEXT)


def _paths() -> dict[str, str]:
    folder = WORK / "a-folder"
    folder.mkdir(exist_ok=True)
    garbage = WORK / "garbage.toml"
    garbage.write_bytes(b"\x89PNG\r\n\x00\xff not toml [[[")
    return {"folder": str(folder), "missing": str(WORK / "missing" / "x.mcap"), "proc": "/proc/no/such.mcap",
            "devnull": "/dev/null", "garbage": str(garbage), "empty": "", "file-as-folder": str(garbage / "x.mcap")}


PATHS = st.sampled_from(sorted(_paths().values()))


def check(runner, app, args: list[str], allowed=(0, 1, 2, 3, 65), kind="command") -> object:
    """Run a command; it may refuse or fail, but only in one line and with a documented code."""
    FUZZ_CASES[kind] += 1
    result = runner.invoke(app, args, catch_exceptions=True)
    if "internal error" in result.output or "Traceback" in result.output:
        FUZZ_CASES["internal error"] += 1
    assert result.exception is None or isinstance(result.exception, SystemExit), \
        f"{args}: {type(result.exception).__name__}: {result.exception}"
    assert "internal error" not in result.output and "Traceback" not in result.output, f"{args}: {result.output}"
    assert result.exit_code in allowed, f"{args}: exit {result.exit_code}: {result.output}"
    if result.exit_code not in (0, 3):
        errors = [line for line in result.stderr.splitlines() if line.startswith("pneumactl: error:")]
        assert len(errors) == 1 or "Usage:" in result.stderr, f"{args}: {result.stderr}"
    return result


@FUZZ
@given(thop=VALUES, tair=VALUES)
def test_design_hop(runner, app, thop, tair):
    check(runner, app, ["design", "hop", "--thop", thop, "--tair", tair, "--json"])


@FUZZ
@given(pa0=VALUES, xmax=VALUES)
def test_design_oscillator(runner, app, pa0, xmax):
    check(runner, app, ["design", "oscillator", "--pa0", pa0, "--xmax", xmax])


@FUZZ
@given(fd=VALUES, psum=VALUES, zeta=VALUES, wn=VALUES, mass=VALUES)
def test_design_impedance(runner, app, fd, psum, zeta, wn, mass):
    check(runner, app, ["design", "impedance", "--fd", fd, "--psum", psum, "--zeta", zeta, "--wn", wn,
                        "--mass", mass])


@FUZZ
@given(p_up=VALUES, p_down=VALUES, temperature=VALUES)
def test_valve_fit_conditions(runner, app, p_up, p_down, temperature):
    check(runner, app, ["valve", "fit", "--p-up-pa", p_up, "--p-down-pa", p_down, "--temperature-k", temperature,
                        "--json"])


SCENARIO_KEYS = ["controller.kp", "controller.kv", "controller.eta", "controller.lambda", "controller.kappa_mm2",
                 "controller.phi_n", "reference.amplitude_mm", "reference.offset_mm", "reference.frequency_hz",
                 "plant.substep_rate_khz", "plant.initial_position_mm", "scenario.seed", "scenario.duration_s",
                 "reference.kind", "plant.friction", "nonsense.key", "controller"]


@FUZZ
@given(key=st.sampled_from(SCENARIO_KEYS), value=VALUES, controller=st.sampled_from(["mrac", "force-smc"]))
def test_sim_with_hostile_overrides(runner, app, key, value, controller):
    if key == "scenario.duration_s":
        try:
            if 0.3 < float(value) <= 86400:  # a valid, merely long run: not what this looks for
                value = "0.3"
        except ValueError:
            pass
    out = WORK / "sim-fuzz.mcap"
    check(runner, app, ["sim", controller, "--set", "scenario.duration_s=0.05", "--set", f"{key}={value}",
                        "-o", str(out), "--force", "--json"])


@FUZZ
@given(duration=VALUES)
def test_run_duration(runner, app, duration):
    try:
        if 0.2 < float(duration) <= 86400:  # valid and long: would only run
            duration = "0.05"
    except ValueError:
        pass
    check(runner, app, ["run", "mrac", "--duration", duration, "-o", str(WORK / "run-fuzz.mcap"), "--force"])


NUMERIC_LINE = re.compile(r"^(\w+) = (-?[0-9][0-9.e+-]*)", re.M)
RECIPE_KEYS = sorted({m.group(1) for m in NUMERIC_LINE.finditer(SLT16)})


@FUZZ
@given(key=st.sampled_from(RECIPE_KEYS), value=st.one_of(NUMBERS.map(repr), TEXT.map(json.dumps),
                                                         st.sampled_from(["true", "[]", "{}", "nan", "inf"])))
def test_hostile_recipe_values(runner, app, key, value):
    # "nan" and "inf" are how TOML spells them: valid floats the recipe must refuse
    text = re.sub(rf"^{key} = [^#\n]*", lambda _: f"{key} = {value} ", SLT16, count=1, flags=re.M)
    rig = WORK / "fuzz-rig.toml"
    rig.write_text(text)
    check(runner, app, ["rigs", "show", str(rig)])
    check(runner, app, ["sim", "mrac", "--rig", str(rig), "--set", "scenario.duration_s=0.05",
                        "-o", str(WORK / "rig-fuzz.mcap"), "--force"])


@FUZZ
@given(where=st.sampled_from(["analyze", "analyze-plot", "sim-o", "run-o", "recover-o", "valve-fit", "rig",
                              "scenario", "valve-plot", "valve-export"]), path=PATHS)
def test_hostile_paths(runner, app, where, path):
    args = {
        "analyze": ["analyze", path],
        "analyze-plot": ["analyze", str(SAMPLE), "--plot", path],
        "sim-o": ["sim", "force-smc", "--set", "scenario.duration_s=0.05", "-o", path],
        "run-o": ["run", "mrac", "--duration", "0.05", "-o", path],
        "recover-o": ["log", "recover", str(SAMPLE), "-o", path],
        "valve-fit": ["valve", "fit", path],
        "rig": ["rigs", "show", path],
        "scenario": ["sim", "mrac", "--scenario", path, "-o", str(WORK / "x.mcap"), "--force"],
        "valve-plot": ["valve", "fit", "--plot", path],
        "valve-export": ["valve", "fit", "--export", path],
    }[where]
    check(runner, app, args)


# --- damaged logs -------------------------------------------------------------------------

SAMPLE_BYTES = SAMPLE.read_bytes()


def check_damaged(runner, app, data: bytes, name: str) -> None:
    path = WORK / f"{name}.mcap"
    path.write_bytes(data)
    result = check(runner, app, ["analyze", str(path), "--json"], allowed=(3, 65), kind="damaged log")
    if result.exit_code == 3:
        assert json.loads(result.stdout)["general"]["complete"] is False, name


@pytest.mark.parametrize("percent", range(1, 100))
def test_truncated_at_every_percent(runner, app, percent):
    check_damaged(runner, app, SAMPLE_BYTES[:len(SAMPLE_BYTES) * percent // 100], f"cut-{percent}")


def _regions() -> dict[str, tuple[int, int]]:
    from mcap.reader import make_reader

    with open(SAMPLE, "rb") as f:
        summary = make_reader(f).get_summary()
    chunks = summary.chunk_indexes
    first, last = chunks[0].chunk_start_offset, chunks[-1].chunk_start_offset + chunks[-1].chunk_length
    summary_start = int.from_bytes(SAMPLE_BYTES[-37 + 9:-37 + 17], "little")
    return {"head": (0, first), "chunks": (first, last), "between": (last, summary_start),
            "summary": (summary_start, len(SAMPLE_BYTES))}


REGIONS = _regions()


@FUZZ
@given(region=st.sampled_from(sorted(REGIONS)), flips=st.lists(st.tuples(st.floats(0, 1, exclude_max=True),
                                                                          st.integers(1, 255)), min_size=1, max_size=8))
def test_random_byte_flips(runner, app, region, flips):
    lo, hi = REGIONS[region]
    data = bytearray(SAMPLE_BYTES)
    for where, mask in flips:
        data[lo + int(where * (hi - lo))] ^= mask
    assume(bytes(data) != SAMPLE_BYTES)  # two flips of one byte can undo each other
    check_damaged(runner, app, bytes(data), "flipped")


# --- the study, claim and playback commands (issue 25) -------------------------------------
# fewer examples: a value that is valid runs a (tiny) study or simulation
FEW = settings(FUZZ, max_examples=max(4, EXAMPLES // 5))
STUDY_BASE = {"--set": "scenario.duration_s=0.05", "--generations": "1", "--population": "2", "--workers": "1",
              "--samples": "2", "--seed": "1", "--batch": "4", "--max-saturation": "0.25"}
STUDY_OPTIONS = ["--generations", "--population", "--workers", "--samples", "--seed", "--batch", "--max-saturation",
                 "--param", "--vary", "--objective", "--require", "--set", "--export", "--plot", "--write",
                 "--scenario", "--rig"]


def _study(command: str, option: str, value: str) -> list[str]:
    args = {"--param": "controller.kp=100:600", "--objective": "peak_force_n"} if command == "tune" else \
        {"--vary": "controller.kp=uniform:100:600"}
    base = {**STUDY_BASE, **args}
    base = {k: v for k, v in base.items() if not (command == "tune" and k == "--samples")
            and not (command == "sweep" and k in ("--generations", "--population"))}
    extra = []
    if option in ("--param", "--vary", "--set", "--require"):
        extra = [option, value if "=" in value or option == "--require" else f"controller.kp={value}"]
    elif option in ("--export", "--plot", "--write"):
        extra = [option, value, "--force"]
    else:
        base[option] = value
    return [command, "mrac", *[a for kv in base.items() for a in kv], *extra]


@FEW
@given(command=st.sampled_from(["tune", "sweep"]), option=st.sampled_from(STUDY_OPTIONS),
       value=st.one_of(VALUES, PATHS, st.sampled_from(["bogus_metric<=1", "peak_force_n<=nan", "-peak_force_n",
                                                       "controller.bogus=1:2", "friction.bogus_n=1:2",
                                                       "controller.kp=2:1", "controller.kp=-5:5:log",
                                                       "controller.kp=normal:1:-1", "controller.kp=grid:1:2:0"])))
def test_tune_and_sweep_options(runner, app, command, option, value):
    if option == "--write" and command == "sweep":
        option = "--export"
    check(runner, app, _study(command, option, value), allowed=(0, 1, 2, 3, 65, 69))


@FEW
@given(option=st.sampled_from(["--thop", "--tair", "--tolerance", "--max-iterations", "--controller", "--rig"]),
       value=st.one_of(VALUES, st.sampled_from(["hop-solenoid", "mrac", "festo-slt16", "bimba-oscillator"])))
def test_design_hop_refine(runner, app, option, value):
    base = {"--thop": "0.4", "--tair": "0.2", "--max-iterations": "1", "--tolerance": "0.01"}
    base[option] = value
    check(runner, app, ["design", "hop", "--refine", *[a for kv in base.items() for a in kv], "--json"])


@FEW
@given(claim=st.one_of(TEXT, st.sampled_from(["table2-1", "fig2-3", "fig4-7", "nope", ""])),
       duration=st.one_of(VALUES, st.just("0.2")), plot=st.one_of(st.none(), PATHS))
def test_paper_check(runner, app, claim, duration, plot):
    try:
        if float(duration) > 0.5:  # a valid long run only runs
            duration = "0.2"
    except ValueError:
        pass
    check(runner, app, ["paper", "check", claim, "--duration", duration, *(["--plot", plot] if plot else []),
                        "--json"])


TEACH = REPO / "sample_logs" / "teach-teach-peg.mcap"


@FEW
@given(cut=st.floats(0.0, 1.0), flips=st.lists(st.integers(0, 10**9), max_size=4), path=st.one_of(st.none(), PATHS))
def test_playback_from_a_damaged_or_hostile_teach_log(runner, app, cut, flips, path):
    if path is None:
        data = bytearray(TEACH.read_bytes()[:int(TEACH.stat().st_size * cut)])
        for f in flips:
            if data:
                data[f % len(data)] ^= 0xFF
        source = WORK / "teach-fuzz.mcap"
        source.write_bytes(bytes(data))
        path = str(source)
    check(runner, app, ["sim", "playback", "--from", path, "--set", "scenario.duration_s=0.1",
                        "-o", str(WORK / "playback-fuzz.mcap"), "--force", "--json"])
