"""Random junk into every file a person writes (issue 27): the protocol, the wrist model, the
power design. Each reader returns something valid or raises one line of InputError, never
another exception; a protocol it returns can make every trial it names, and passes the published
JSON Schema (an editor never flags a file the reader takes)."""

import copy
import json

import jsonschema
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from analysis.power.estimate import design_source
from hardware.control.trial import build_strategy
from hardware.robots.wrist_model import WristModel
from lqrl.errors import InputError
from study.protocol import load_protocol, parse_protocol, protocol_schema

GOOD = load_protocol().to_dict()
SCHEMA = jsonschema.Draft7Validator(json.loads(protocol_schema()))
SETTINGS = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])

#: values a TOML or JSON file can hold, and some it cannot (None), of every size
leaf = st.one_of(
    st.none(), st.booleans(), st.integers(), st.integers(-10**400, 10**400),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=30),
    st.sampled_from(["", "$x", "<b>", "all", "a\nb", "\x00", "1e400", "wrist", "lqrl"]))
junk = st.recursive(leaf, lambda inner: st.one_of(
    st.lists(inner, max_size=8), st.dictionaries(st.text(max_size=8), inner, max_size=4)),
    max_leaves=12)


def _paths(node, prefix=()):
    """Every place in a nested dict/list a value sits."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


def _put(tree, path, value):
    if not path:
        return value
    node = tree
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return tree


def _one_line(exc: InputError) -> None:
    msg = str(exc)
    assert msg and "\n" not in msg and len(msg) < 600, msg


def _edited(data, base):
    raw = copy.deepcopy(base)
    for _ in range(data.draw(st.integers(1, 3))):
        paths = list(_paths(raw))
        path = data.draw(st.sampled_from(paths))
        raw = _put(raw, path, data.draw(junk))
    return raw


@SETTINGS
@given(st.data())
def test_the_protocol_reader_takes_any_junk(data):
    raw = _edited(data, GOOD)
    try:
        protocol = parse_protocol(raw, "junk.toml")
    except InputError as exc:
        _one_line(exc)
        return
    for strategy in protocol.strategies:  # what it accepted can run
        for task in protocol.tasks:
            build_strategy(protocol.trial_spec(strategy, task))
    json.loads(protocol.to_json())
    assert not list(SCHEMA.iter_errors(raw))


@SETTINGS
@given(st.binary(max_size=300))
def test_the_protocol_file_reader_takes_any_bytes(tmp_path_factory, blob):
    path = tmp_path_factory.mktemp("p") / "junk.toml"
    path.write_bytes(blob)
    try:
        load_protocol(path)
    except InputError as exc:
        _one_line(exc)


WRIST = {"gravity": 9.81, "PS": {"mass": 1.79, "com": [0.0, 0.0, -0.05],
                                 "inertia": [1e-3, 2e-3, 2e-3], "rotor": 0.0048},
         "FE": {"mass": 1.0}, "RU": {"rotor": 1e-4}}


def _toml(value) -> str:
    """A TOML rendering of junk where TOML can hold it (None and NaN keys aside): the readers
    get files, so the junk goes through tomllib as a lab's file would."""
    def scalar(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float):
            return "nan" if v != v else ("inf" if v == np.inf else "-inf" if v == -np.inf
                                         else repr(v))
        if isinstance(v, int):
            return str(v)
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(scalar(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{json.dumps(k)} = {scalar(x)}" for k, x in v.items()) + "}"
        return '"none"'
    return "\n".join(f"{json.dumps(k)} = {scalar(v)}" for k, v in value.items()) + "\n"


def _junk_file(tmp_path_factory, data, base: dict, name: str):
    """``base`` edited by hypothesis, written as TOML (what TOML cannot hold, the reader gets
    as it is rendered: junk too) to a fresh folder's ``name``."""
    raw = _edited(data, base)
    path = tmp_path_factory.mktemp(name.split(".")[0]) / name
    path.write_text(_toml(raw) if isinstance(raw, dict) else f"x = {json.dumps(str(raw))}\n")
    return path


@SETTINGS
@given(st.data())
def test_the_wrist_model_reader_takes_any_junk(tmp_path_factory, data):
    path = _junk_file(tmp_path_factory, data, WRIST, "wrist.toml")
    try:
        model = WristModel.from_toml(path)
    except InputError as exc:
        _one_line(exc)
        return
    assert np.all(np.isfinite(model.params()))


DESIGN = {"measure": "cost", "strategies": ["share", "deform", "lqrl"],
          "tasks": ["global", "local", "timing"], "sd": 30.0, "r": 0.5,
          "means": {"global": [52.0, 55.0, 77.0], "local": [13.0, 15.0, 25.0],
                    "timing": [48.0, 53.0, 73.0]}}


@SETTINGS
@given(st.data())
def test_the_design_reader_takes_any_junk(tmp_path_factory, data):
    path = _junk_file(tmp_path_factory, data, DESIGN, "design.toml")
    try:
        source = design_source(path)
    except InputError as exc:
        _one_line(exc)
        return
    drawn = source.draw(np.random.default_rng(0), 2, 3)
    assert all(np.all(np.isfinite(v)) for v in drawn.values())
