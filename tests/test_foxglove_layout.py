"""docs/foxglove-layout.json against what the Foxglove app reads, without the app: the layout's
structure and panel configurations (key sets of Foxglove's LayoutData, PlotConfig and PlotPath,
StateTransitionConfig and RawMessagesPanelConfig), every message path against the channels the
recorder and the live server publish (their schemas read from the code, and the messages of a
recorded run), and the schemas against the JSON Schema subset Foxglove's reader takes."""
import json
import re
from pathlib import Path

import pytest

pytest.importorskip("mcap")

from fsm import IntrospectionPlugin
from introspection.commands.sim_trials import run_sim_trial
from introspection.commands.telemetry_options import with_telemetry
from introspection.telemetry import CHANNELS, Telemetry

from telemetry_stubs import StubIntrospector, read_mcap

LAYOUT = Path(__file__).parent.parent / "docs" / "foxglove-layout.json"
TITLE = "foxglovePanelTitle"     # Foxglove's key for a panel's own title, in any panel's config
LAYOUT_KEYS = {"configById", "layout", "globalVariables", "userNodes", "playbackConfig", "version"}
TIMESTAMPS = {"receiveTime", "headerStamp"}
PANELS = {   # panel type -> (config keys, keys of each entry of `paths`, leaf types a path may end on)
    "Plot": ({"paths", "minXValue", "maxXValue", "minYValue", "maxYValue", "showLegend", "legendDisplay",
              "showPlotValuesInLegend", "showXAxisLabels", "showYAxisLabels", "isSynced", "xAxisVal",
              "xAxisPath", "followingViewWidth", "sidebarDimension", TITLE},
             {"value", "enabled", "color", "label", "timestampMethod", "showLine", "lineSize"},
             {"number", "integer", "boolean"}),
    "StateTransitions": ({"paths", "isSynced", "xAxisMaxValue", "xAxisMinValue", "xAxisRange", "showPoints",
                          TITLE},
                         {"value", "enabled", "color", "label", "timestampMethod"},
                         {"string", "integer", "boolean"}),
    "RawMessages": ({"topicPath", "diffEnabled", "diffMethod", "diffTopicPath", "showFullMessageForDiff",
                     "expansion", "fontSize", TITLE}, set(), None),
}
# the JSON Schema subset Foxglove's reader turns into message definitions: one type per field
FIELD_TYPES = {"boolean", "string", "number", "integer", "object", "array"}
# a message path: a topic, then field names (no slices or filters in this layout)
PATH = re.compile(r"^(/[A-Za-z0-9_/]+)((?:\.[A-Za-z_][A-Za-z0-9_]*)*)$")


def layout() -> dict:
    return json.loads(LAYOUT.read_text())


def leaves(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert set(node) <= {"direction", "first", "second", "splitPercentage"}, node
    assert node["direction"] in ("row", "column") and 0 < node.get("splitPercentage", 50) < 100
    return leaves(node["first"]) + leaves(node["second"])


def message_paths(doc) -> list[tuple[str, str, set | None]]:
    """(panel id, message path, leaf types it may end on) of every path in the layout."""
    out = []
    for pid, config in doc["configById"].items():
        _, _, leaf_types = PANELS[pid.split("!")[0]]
        out += [(pid, p["value"], leaf_types) for p in config.get("paths", [])]
        if "topicPath" in config:
            out.append((pid, config["topicPath"], None))
    return out


def resolve(path: str) -> tuple[str, list[str]]:
    m = PATH.match(path)
    assert m, f"{path!r} is not a topic and field names"
    return m.group(1), [f for f in m.group(2).split(".") if f]


def test_the_layout_has_foxglove_s_structure():
    doc = layout()
    assert {"configById", "layout", "globalVariables", "userNodes"} <= set(doc) <= LAYOUT_KEYS
    assert doc["globalVariables"] == {} and doc["userNodes"] == {}
    assert sorted(leaves(doc["layout"])) == sorted(doc["configById"])
    for pid, config in doc["configById"].items():
        kind, _, suffix = pid.partition("!")
        assert kind in PANELS and re.fullmatch(r"[A-Za-z0-9]+", suffix), pid
        keys, path_keys, _ = PANELS[kind]
        assert set(config) <= keys, (pid, set(config) - keys)
        assert isinstance(config.get(TITLE), str) and "title" not in config   # "title": Plot's old key
        for p in config.get("paths", []):
            assert set(p) <= path_keys and p["timestampMethod"] in TIMESTAMPS, (pid, p)
            assert p.get("enabled", True) is True, (pid, p)
        if kind == "Plot":
            assert config["xAxisVal"] == "timestamp" and config["legendDisplay"] in ("floating", "top", "left",
                                                                                      "none")
        if kind == "RawMessages":
            assert config["diffMethod"] in ("custom", "previous message")


def test_every_message_path_names_a_published_channel_and_field():
    """Against the schemas of the code: a channel or field renamed there breaks this test."""
    paths = message_paths(layout())
    assert {p for _, p, _ in paths} >= {"/wrench.force.x", "/wrench.torque.z", "/skill.name",
                                        "/introspection.loglik", "/introspection.threshold",
                                        "/introspection.score", "/introspection.limit", "/events"}
    for pid, path, leaf_types in paths:
        topic, fields = resolve(path)
        assert topic in CHANNELS, f"{pid}: {path}: no channel {topic}"
        schema = CHANNELS[topic][1]
        for f in fields:
            assert f in schema.get("properties", {}), f"{pid}: {path}: {topic} has no field {f!r}"
            schema = schema["properties"][f]
        if leaf_types is not None:
            assert schema["type"] in leaf_types, f"{pid}: {path} ends on a {schema['type']}"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A simulated run's messages as recorded, with anomalies raised (and recovered from)."""
    out = tmp_path_factory.mktemp("run") / "t"
    with Telemetry() as tel:
        plugin = IntrospectionPlugin(StubIntrospector(), consecutive=3)
        plugins, _ = with_telemetry(tel, [plugin], plugin, out, mcap=True)
        run_sim_trial(None, 1, 200.0, out=out, plugins=plugins)
    msgs, _ = read_mcap(out / "trial.mcap")
    return msgs


def conforms(value, schema, where):
    """`value` is of the schema's one type (null standing for a number that is not finite or a
    name that is not there), and an object holds only the fields the schema names."""
    if value is None:
        return
    kind = schema["type"]
    if kind == "object":
        assert isinstance(value, dict), where
        extra = set(value) - set(schema["properties"])
        assert not extra, f"{where}: fields {sorted(extra)} not in the schema"
        for k, v in value.items():
            conforms(v, schema["properties"][k], f"{where}.{k}")
    else:
        ok = {"string": str, "boolean": bool, "number": (int, float), "integer": int}[kind]
        assert isinstance(value, ok) and (kind == "boolean" or not isinstance(value, bool)), (where, value)


def test_the_recorded_messages_follow_their_schemas(recorded):
    assert set(recorded) == set(CHANNELS)
    assert "anomaly" in {m["event"] for _, m in recorded["/events"]}
    for topic, msgs in recorded.items():
        for _, m in msgs:
            conforms(m, CHANNELS[topic][1], topic)


def test_every_message_path_has_values_in_a_recorded_run(recorded):
    for pid, path, _ in message_paths(layout()):
        topic, fields = resolve(path)
        values = []
        for _, m in recorded[topic]:
            for f in fields:
                m = m.get(f) if isinstance(m, dict) else None
            values.append(m)
        assert any(v is not None for v in values), f"{pid}: {path}: no value in the recording"


def test_the_schemas_are_what_foxglove_s_json_schema_reader_takes():
    def check(schema, where):
        assert schema["type"] == "object" and isinstance(schema["properties"], dict), where
        for name, field in schema["properties"].items():
            assert isinstance(field.get("type"), str) and field["type"] in FIELD_TYPES, (f"{where}.{name}", field)
            if field["type"] == "object":
                check(field, f"{where}.{name}")

    for topic, (name, schema) in CHANNELS.items():
        assert re.fullmatch(r"[A-Za-z]+(\.[A-Za-z]+)+", name), name
        check(schema, topic)
