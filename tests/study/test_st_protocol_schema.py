"""The protocol's JSON Schema (docs/protocol.schema.json), which editors check a protocol with
while it is typed: generated from the reader's own definition, so it stays true."""

import json
import tomllib
from pathlib import Path

import jsonschema
import pytest

from lqrl.errors import InputError
from study.protocol import PAPER, load_protocol, parse_protocol, protocol_schema

ROOT = Path(__file__).resolve().parents[2]
COMMITTED = ROOT / "docs" / "protocol.schema.json"


def test_the_published_schema_is_the_one_the_reader_is_built_from():
    assert COMMITTED.read_text(encoding="utf-8") == protocol_schema(), (
        "regenerate it: .venv/bin/python -c \"from study.protocol import protocol_schema; "
        "open('docs/protocol.schema.json', 'w').write(protocol_schema())\"")


@pytest.fixture(scope="module")
def validator():
    schema = json.loads(COMMITTED.read_text(encoding="utf-8"))
    jsonschema.Draft7Validator.check_schema(schema)
    return jsonschema.Draft7Validator(schema)


def test_the_papers_protocol_and_its_stored_form_pass_the_schema(validator):
    assert not list(validator.iter_errors(tomllib.loads(PAPER.read_text(encoding="utf-8"))))
    assert not list(validator.iter_errors(load_protocol().to_dict()))


@pytest.mark.parametrize("edit, says", [
    (lambda r: r["study"].update(duraton=35.0), "'duraton' was unexpected"),
    (lambda r: r["tasks"]["global"].update(theta0="up"), "is not of type 'array'"),
    (lambda r: r["questionnaire"][0].update(reverse="yes"), "is not of type 'boolean'"),
    (lambda r: r["study"].update(practice_trials=11), "greater than the maximum of 10"),
    (lambda r: r.pop("cost"), "'cost' is a required property"),
])
def test_what_an_editor_is_told_the_reader_refuses_too(validator, edit, says):
    raw = load_protocol().to_dict()
    edit(raw)
    assert says in " ".join(e.message for e in validator.iter_errors(raw))
    with pytest.raises(InputError):
        parse_protocol(raw, "my.toml")
