"""Every shipped recipe loads and cites a source for each value; bad recipes fail clearly (exit 65)."""


import re

import pytest

from pneumactl.errors import RecipeError
from pneumactl.rig.recipe import list_names, load_rig, load_valve, recipes_dir

RIGS = list_names("rigs")
VALVES = list_names("valves")


def test_the_four_rigs_of_the_dissertation_are_shipped():
    assert {"festo-slt16", "festo-slt20", "bimba-hopper", "bimba-oscillator"} <= set(RIGS)


@pytest.mark.parametrize("name", RIGS)
def test_every_rig_loads_and_every_value_has_a_source(name):
    rig = load_rig(name)
    assert rig.name == name
    missing = [e.written for e in rig.entries if not e.source]
    assert missing == [], f"values without a source comment: {missing}"
    assert rig.valves and rig.sensors


@pytest.mark.parametrize("name", VALVES)
def test_every_valve_loads_and_every_value_has_a_source(name):
    recipe = load_valve(name)
    assert [e.written for e in recipe.entries if not e.source] == []


def test_paper_values_of_the_slt16():
    r = load_rig("festo-slt16")
    assert r.cylinder.bore_m == pytest.approx(0.016)
    assert r.cylinder.rod_m == pytest.approx(0.006)
    assert r.cylinder.stroke_m == pytest.approx(0.100)
    assert r.load.total_mass_kg == pytest.approx(1.05)  # ch. II §5: "changed from 1.05kg"
    assert r.air.polytropic_index == 1.0
    assert r.gravity_m_s2 == pytest.approx(9.81)
    p = r.sensors["pressure_a"]
    assert p.to_si(0.0) == pytest.approx(101325.0)  # gauge transducer: 0 V = atmosphere
    assert p.to_volts(p.to_si(3.3)) == pytest.approx(3.3)


def test_paper_values_of_the_hopper_in_inches():
    r = load_rig("bimba-hopper")
    assert r.cylinder.bore_m == pytest.approx(0.39 * 0.0254)
    assert r.cylinder.rod_m == pytest.approx(0.125 * 0.0254)
    assert r.cylinder.stroke_m == pytest.approx(0.254)
    assert r.ground.stiffness_n_m == pytest.approx(1e6) and r.ground.damping_n_s_m == pytest.approx(1000)
    assert r.air.polytropic_index == pytest.approx(1.4)


def _variant(tmp_path, name, old, new, count=1):
    text = (recipes_dir() / "rigs" / "festo-slt16.toml").read_text()
    assert old in text, old
    path = tmp_path / f"{name}.toml"
    path.write_text(text.replace(old, new, count))
    return path


BAD = [
    ("unknown-key", "bore_mm = 16", "bore_mm = 16\nbroe_mm = 16", "cylinder.broe_mm", "unknown key"),
    ("missing-value", "stroke_mm = 100  # ch. II §5: \"a stroke length of 100 mm\"\n", "",
     "cylinder.stroke_<unit>", "missing"),
    ("wrong-unit", "bore_mm = 16", "bore_kg = 16", "cylinder.bore_kg", "wrong unit"),
    ("unknown-unit", "bore_mm = 16", "bore_furlong = 16", "cylinder.bore_furlong", "unknown unit"),
    ("no-unit", "bore_mm = 16", "bore = 16", "cylinder.bore", "unit in the key"),
    ("rod-ge-bore", "rod_mm = 6", "rod_mm = 16", "cylinder.rod", "smaller than the bore"),
    ("negative-volume", "dead_volume_a_cm3 = 2.0", "dead_volume_a_cm3 = -2.0", "cylinder.dead_volume_a_cm3",
     "non-negative volume"),
    ("supply-below-atm", "supply_pressure_barg = 6", "supply_pressure_barg = -0.5", "air.supply_pressure",
     "above atmosphere"),
    ("not-a-number", "bore_mm = 16", 'bore_mm = "sixteen"', "cylinder.bore_mm", "expected a positive length"),
    ("bad-choice", 'orientation = "vertical-down"', 'orientation = "sideways"', "rig.orientation", "one of"),
    ("bad-toml", "bore_mm = 16", "bore_mm = = 16", "", "invalid TOML"),
    ("unknown-section", "[load]", "[lode]", "[lode]", "unknown section"),
]


@pytest.mark.parametrize("name, old, new, key, expected", BAD, ids=[b[0] for b in BAD])
def test_bad_recipe_names_file_key_and_expectation(tmp_path, name, old, new, key, expected):
    path = _variant(tmp_path, name, old, new)
    with pytest.raises(RecipeError) as info:
        load_rig(path)
    message = str(info.value)
    assert message.startswith(str(path))
    assert key in message and expected in message
    assert "\n" not in message


@pytest.mark.parametrize("name, old, new, key, expected", BAD, ids=[b[0] for b in BAD])
def test_bad_recipe_cli_exit_65_one_line(tmp_path, runner, app, name, old, new, key, expected):
    path = _variant(tmp_path, name, old, new)
    result = runner.invoke(app, ["rigs", "show", str(path)])
    assert result.exit_code == 65
    assert "Traceback" not in result.output
    lines = [l for l in result.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and key in lines[0] and expected in lines[0]


def test_unknown_rig_name(runner, app):
    result = runner.invoke(app, ["rigs", "show", "festo-slt99"])
    assert result.exit_code == 65
    assert "no such rig recipe" in result.stderr and "festo-slt16" in result.stderr


def test_user_recipe_path_works_wherever_a_name_does(tmp_path, runner, app):
    path = _variant(tmp_path, "mine", 'name = "festo-slt16"', 'name = "my-rig"')
    assert runner.invoke(app, ["rigs", "show", str(path)]).exit_code == 0
    # 40 N would need P_bd below atmosphere on the SLT-16 (exit 2); 20 N can be built
    assert runner.invoke(app, ["design", "impedance", "--rig", str(path), "--fd", "20", "--json"]).exit_code == 0


def test_gauge_and_absolute_units_agree(tmp_path):
    path = _variant(tmp_path, "abs", "supply_pressure_barg = 6", "supply_pressure_kpa = 701.325")
    assert load_rig(path).air.p_supply_pa == pytest.approx(load_rig("festo-slt16").air.p_supply_pa)


OVERRIDES = ["friction.coulomb_neg_n=4.5", "load.payload_mass_kg=0.25", "limits.max_consecutive_late_cycles=40",
             "valve.0.safe_voltage_v=5.0"]


@pytest.mark.parametrize("name", list_names("rigs"))
def test_overrides_give_the_rig_of_a_file_with_those_values_written(tmp_path, name):
    """A study's overrides go through plain dicts, not tomlkit: the rig they give must be the one
    read from a recipe file with the same values written into it by tomlkit."""
    import dataclasses

    import tomlkit

    base = recipes_dir() / "rigs" / f"{name}.toml"
    doc = tomlkit.parse(base.read_text())
    wanted = [o for o in OVERRIDES if not o.startswith("valve.") or "channel" in doc["valve"][0]]
    for item in wanted:
        dotted, value = item.split("=")
        parts = dotted.split(".")
        node = doc[parts[0]][int(parts[1])] if len(parts) == 3 else doc[parts[0]]
        for key in [k for k in node if k.startswith(parts[-1].rsplit("_", 1)[0] + "_")]:
            del node[key]  # the value as written in another unit goes, as an override replaces it
        node[parts[-1]] = tomlkit.parse(f"v = {value}")["v"]
    edited = tmp_path / f"{name}.toml"
    edited.write_text(tomlkit.dumps(doc))
    for v in doc["valve"]:  # valve models given as paths stay where they were
        assert "/" not in str(v["model"])
    overridden, written = load_rig(name, wanted), load_rig(edited)
    assert overridden.friction.coulomb_neg_n == pytest.approx(4.5)
    assert overridden.load.payload_mass_kg == pytest.approx(0.25)
    same = {f.name for f in dataclasses.fields(overridden)} - {"path", "entries"}
    for field in same:
        assert getattr(overridden, field) == getattr(written, field), field
    assert {e.key: e.value for e in overridden.entries} == {e.key: e.value for e in written.entries}


@pytest.mark.parametrize("item, says", [
    ("valve.0=1", "[valve] is a list of tables: give its number, as valve.0.key=value"),
    ("rig.name.x=1", "rig.name is a value, not a table"),
    ("nosuch.x=1", "the rig recipe has no [nosuch] section"),
])
def test_an_override_into_no_table_is_one_usage_line(item, says):
    from pneumactl.errors import UsageError

    with pytest.raises(UsageError, match=re.escape(says)):
        load_rig("festo-slt16", [item])


def test_a_remembered_section_is_told_apart_from_one_that_differs_only_in_type():
    """`rig/schema.py` remembers each validated section by its content (a study loads one recipe
    thousands of times). 40 and 40.0, 1 and true are equal in Python and hash alike: the integer
    limit takes only the first of each, however often and in whatever order they come."""
    from pneumactl.errors import UsageError

    key = "limits.max_consecutive_late_cycles"
    for _ in range(2):
        assert load_rig("festo-slt16", [f"{key}=40"]).limits.max_consecutive_late_cycles == 40
        for text in ("40.0", "true"):
            with pytest.raises(UsageError, match="max_consecutive_late_cycles"):
                load_rig("festo-slt16", [f"{key}={text}"])
        assert load_rig("festo-slt16", [f"{key}=1"]).limits.max_consecutive_late_cycles == 1
