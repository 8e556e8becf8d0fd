"""Viewer layouts for a rig's run logs: Foxglove (layout JSON) and PlotJuggler (layout XML).

A layout is computed from the channels a log of that rig and controller holds (topic ->
float64 field names, see docs/log-format.md), so every series it names is a field of such a
log. Panels group fields by what they measure, which the field's unit suffix says: positions,
velocities, forces, pressures, each valve's command, mass flows, the controller's estimates
(one tab per unit), the loop's timing (a live run) or the plant's truth (a simulation), and
the run's events.

Written by hand rather than through foxglove-sdk's layout classes: the file is a few
dictionaries, and the SDK is a compiled package of tens of MB a lab would install only for them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

from ..units import unit_symbol
from . import schemas

# the unit suffixes a panel plots, longest first so `_m_s2` is not read as `_m`
_SUFFIXES = ("n_s_m", "m_s2", "m_s3", "kg_s", "m_s", "n_s", "m2", "pa", "kg", "n", "m", "v", "s", "j")
# colours of the series of one panel (matplotlib's tab10, which PlotJuggler also uses)
_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
            "#bcbd22", "#17becf")


@dataclass(frozen=True)
class Series:
    topic: str
    field: str

    @property
    def label(self) -> str:
        """`x_d_m` -> `x_d [m]`: the name a legend shows, with its unit."""
        unit = unit_suffix(self.field)
        name = self.field[: -len(unit) - 1] if unit else self.field
        where = "" if self.topic == schemas.STATE_TOPIC else f" ({self.topic.strip('/').split('/')[-1]})"
        return f"{name}{where} [{unit_symbol(unit)}]" if unit else f"{name}{where}"


@dataclass(frozen=True)
class Panel:
    title: str
    series: tuple[Series, ...]


@dataclass(frozen=True)
class Layout:
    """Panels in three places: the main column pair, tabs of estimates, tabs of timing or truth."""
    name: str
    left: tuple[Panel, ...]
    right: tuple[Panel, ...]
    estimates: tuple[Panel, ...]
    diagnostics: tuple[Panel, ...]
    events: bool

    def panels(self) -> tuple[Panel, ...]:
        return self.left + self.right + self.estimates + self.diagnostics

    def topics_and_fields(self) -> set[tuple[str, str]]:
        return {(s.topic, s.field) for p in self.panels() for s in p.series}


def unit_suffix(field: str) -> str:
    """The SI unit suffix of a log field (`p_a_pa` -> `pa`, `xdot_m_s` -> `m_s`), or "" for none."""
    for suffix in _SUFFIXES:
        if field.endswith("_" + suffix) and len(field) > len(suffix) + 1:
            return suffix
    return ""


def _pick(channels: dict, topics: tuple[str, ...], suffix: str | None) -> tuple[Series, ...]:
    return tuple(Series(t, f) for t in topics for f in channels.get(t, ()) if f != "t_s"
                 and (suffix is None or unit_suffix(f) == suffix))


def _by_unit(title: str, channels: dict, topic: str) -> tuple[Panel, ...]:
    """One panel per unit of a topic's fields, in the order they first appear."""
    units: list[str] = []
    for f in channels.get(topic, ()):
        if f != "t_s" and unit_suffix(f) not in units:
            units.append(unit_suffix(f))
    return tuple(Panel(f"{title} [{unit_symbol(u)}]" if u else title,
                       tuple(Series(topic, f) for f in channels[topic] if f != "t_s" and unit_suffix(f) == u))
                 for u in units)


def build_layout(name: str, channels: dict[str, tuple[str, ...]], has_events: bool = True) -> Layout:
    """The layout of a log with these channels (topic -> fields, `t_s` first)."""
    measured = (schemas.STATE_TOPIC, schemas.REFERENCE_TOPIC)
    left = [Panel("Position [m]", _pick(channels, measured, "m")),
            Panel("Velocity [m/s]", _pick(channels, measured, "m_s")),
            Panel("Force [N]", _pick(channels, measured, "n")),
            Panel("Pressure [Pa]", _pick(channels, measured, "pa"))]
    commands = channels.get(schemas.COMMAND_TOPIC, ())
    # a valve's command: volts for a proportional valve, a switch state (no unit) for an on/off one
    right = [Panel("Valve commands [V]", _pick(channels, (schemas.COMMAND_TOPIC,), "v")),
             Panel("Valve switches (0 closed, 1 open)", tuple(Series(schemas.COMMAND_TOPIC, f) for f in commands
                                                              if f != "t_s" and not unit_suffix(f))),
             Panel("Mass flow [kg/s]", _pick(channels, (schemas.COMMAND_TOPIC,), "kg_s"))]
    diagnostics = _by_unit("Loop timing", channels, schemas.TIMING_TOPIC)
    if schemas.TRUTH_TOPIC in channels:
        diagnostics += _by_unit("Plant truth", channels, schemas.TRUTH_TOPIC)
    return Layout(name, tuple(p for p in left if p.series), tuple(p for p in right if p.series),
                  _by_unit("Estimate", channels, schemas.ESTIMATE_TOPIC), diagnostics, has_events)


# --- Foxglove -------------------------------------------------------------------------------

def _plot_config(panel: Panel) -> dict:
    return {"title": panel.title,
            "paths": [{"value": f"{s.topic}.{s.field}", "enabled": True, "timestampMethod": "receiveTime",
                       "label": s.label, "color": _COLOURS[i % len(_COLOURS)]} for i, s in enumerate(panel.series)],
            "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True, "legendDisplay": "floating",
            "showPlotValuesInLegend": False, "isSynced": True, "xAxisVal": "timestamp", "sidebarDimension": 240}


def _stack(ids: list, direction: str):
    """A mosaic tree splitting its items evenly along `direction` ("column": one above another)."""
    if len(ids) == 1:
        return ids[0]
    return {"first": ids[0], "second": _stack(ids[1:], direction), "direction": direction,
            "splitPercentage": 100.0 / len(ids)}


def foxglove_json(layout: Layout) -> str:
    """The layout as Foxglove's layout JSON (Layouts -> Import from file)."""
    config: dict[str, dict] = {}

    def add(kind: str, cfg: dict) -> str:
        panel_id = f"{kind}!{layout.name[:12]}{len(config):02d}".replace(" ", "-")
        config[panel_id] = cfg
        return panel_id

    def plots(panels) -> list[str]:
        return [add("Plot", _plot_config(p)) for p in panels]

    def tabs(title: str, panels) -> list[str]:
        if not panels:
            return []
        return [add("Tab", {"activeTabIdx": 0, "tabs": [{"title": p.title, "layout": pid}
                                                         for p, pid in zip(panels, plots(panels))]})]

    left = plots(layout.left)
    right = plots(layout.right) + tabs("Estimates", layout.estimates) + tabs("Diagnostics", layout.diagnostics)
    if layout.events:
        right.append(add("RosOut", {"searchTerms": [], "minLogLevel": schemas.DEBUG,
                                    "topicToRender": schemas.EVENTS_TOPIC, "nameFilter": {}}))
    columns = [_stack(c, "column") for c in (left, right) if c]
    tree = _stack(columns, "row")
    return json.dumps({"configById": config, "globalVariables": {}, "userNodes": {}, "linkedGlobalVariables": [],
                       "playbackConfig": {"speed": 1.0, "messageOrder": "receiveTime"}, "layout": tree},
                      indent=2) + "\n"


def foxglove_series(text: str) -> set[tuple[str, str]]:
    """(topic, field) of every plotted path of a Foxglove layout; a path is `/topic.field`."""
    out = set()
    for cfg in json.loads(text)["configById"].values():
        for path in cfg.get("paths", ()):
            topic, _, field = path["value"].rpartition(".")
            out.add((topic, field))
    return out


# --- PlotJuggler ----------------------------------------------------------------------------

def _dock_area(panel: Panel, indent: str) -> list[str]:
    lines = [f"{indent}<DockArea name={quoteattr(panel.title)}>",
             f'{indent} <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">',
             f'{indent}  <range left="0" right="1" top="1" bottom="0"/>',
             f"{indent}  <limitY/>"]
    # PlotJuggler names a ROS 2 message's field by its path: /topic/field
    lines += [f"{indent}  <curve name={quoteattr(f'{s.topic}/{s.field}')} color=\"{_COLOURS[i % len(_COLOURS)]}\"/>"
              for i, s in enumerate(panel.series)]
    return lines + [f"{indent} </plot>", f"{indent}</DockArea>"]


def _splitter(items: list[list[str]], orientation: str, indent: str) -> list[str]:
    """A PlotJuggler splitter ("-": one above another, "|": side by side) of equal parts."""
    if len(items) == 1:
        return items[0]
    sizes = ";".join([f"{1 / len(items):.6f}"] * len(items))
    out = [f'{indent}<DockSplitter orientation="{orientation}" count="{len(items)}" sizes="{sizes}">']
    for it in items:
        out += [" " + line for line in it]
    return out + [f"{indent}</DockSplitter>"]


def _tab(name: str, columns: list[tuple[Panel, ...]]) -> list[str]:
    ind = "     "
    cols = [_splitter([_dock_area(p, ind) for p in c], "-", ind) for c in columns if c]
    return ["  <Tab tab_name=" + quoteattr(name) + ' containers="1">', "   <Container>",
            *_splitter(cols, "|", "    "),
            "   </Container>", "  </Tab>"]


def plotjuggler_xml(layout: Layout) -> str:
    """The layout as a PlotJuggler layout file (File -> Load layout). PlotJuggler has no log
    panel: the events are text, which it does not plot."""
    tab_list = [("signals", [layout.left, layout.right])]
    tab_list += [("estimates", [layout.estimates])] if layout.estimates else []
    tab_list += [("timing" if any(s.topic == schemas.TIMING_TOPIC for p in layout.diagnostics for s in p.series)
                  else "truth", [layout.diagnostics])] if layout.diagnostics else []
    lines = ["<?xml version='1.0' encoding='UTF-8'?>", "<root>",
             ' <tabbed_widget name="Main Window" parent="main_window">']
    for name, cols in tab_list:
        lines += _tab(name, cols)
    lines += ['  <currentTabIndex index="0"/>', " </tabbed_widget>", " <use_relative_time_offset enabled=\"1\"/>",
              " <Plugins>", '  <plugin ID="DataLoad MCAP"/>', " </Plugins>", " <customMathEquations/>",
              " <snippets/>", "</root>"]
    return "\n".join(lines) + "\n"


def plotjuggler_series(text: str) -> set[tuple[str, str]]:
    """(topic, field) of every curve of a PlotJuggler layout; a curve is `/topic/field`."""
    import xml.etree.ElementTree as ET

    return {tuple(c.get("name").rsplit("/", 1)) for c in ET.fromstring(text).iter("curve")}
