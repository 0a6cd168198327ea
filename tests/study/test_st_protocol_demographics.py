"""The protocol's [[demographics]]: fixed choices only, checked when read, stored with the study."""

import copy
import json

import pytest

from lqrl.errors import InputError
from study.protocol import PREFER_NOT, load_protocol, parse_protocol, protocol_from_json

PAPER = load_protocol()


def test_the_papers_protocol_asks_what_section_7_reports():
    fields = {d.name: d for d in PAPER.demographics}
    assert list(fields) == ["age_range", "sex", "handedness", "hand_used",
                            "technical_background"]
    assert fields["sex"].choices == ("female", "male", "other")
    assert "19" not in fields["age_range"].choices and "18-24" in fields["age_range"].choices
    assert all(PREFER_NOT not in d.choices for d in PAPER.demographics)
    assert PAPER.demographic("sex") is fields["sex"]
    with pytest.raises(InputError, match="unknown demographic field 'name'"):
        PAPER.demographic("name")


def test_demographics_round_trip_through_the_stored_form():
    q = protocol_from_json(PAPER.to_json())
    assert q.demographics == PAPER.demographics and q.fingerprint == PAPER.fingerprint


def test_a_protocol_stored_before_demographics_still_loads_with_none():
    raw = copy.deepcopy(PAPER.to_dict())
    del raw["demographics"]
    old = protocol_from_json(json.dumps(raw))
    assert old.demographics == ()
    assert "demographics" not in old.to_dict()  # stored (and fingerprinted) as it was
    assert old.fingerprint != PAPER.fingerprint


def _field(**kw):
    return {"name": "age_range", "label": "Age range", "choices": ["18-24", "25-34"]} | kw


@pytest.mark.parametrize("demographics, key, what", [
    ({"name": "x"}, "demographics", "list of [[demographics]]"),
    (["age"], "demographics[0]", "expected a table"),
    ([_field(free_text=True)], "demographics[0].free_text", "unknown key"),
    ([_field(name="Age Range")], "demographics[0].name", "lowercase"),
    ([_field(name="2nd")], "demographics[0].name", "lowercase"),
    ([_field(name="participant_id")], "demographics[0].name", "participants table"),
    ([_field(name="age")], "demographics[0].name", "age_range"),
    ([_field(), _field(label="Again")], "demographics[1].name", "listed twice"),
    ([_field(choices=[])], "demographics[0].choices", "non-empty list"),
    ([_field(choices="18-24")], "demographics[0].choices", "non-empty list"),
    ([_field(choices=["18-24", "18-24"])], "demographics[0].choices", "listed twice"),
    ([_field(choices=["18-24", 25])], "demographics[0].choices", "without surrounding"),
    ([_field(choices=[" 18-24"])], "demographics[0].choices", "without surrounding"),
    ([_field(choices=["a\tb"])], "demographics[0].choices", "plain text"),
    ([_field(choices=["<b>x</b>"])], "demographics[0].choices", "HTML"),
    ([_field(choices=["Prefer not to say"])], "demographics[0].choices", "every field"),
    ([_field(choices=["n/a"])], "demographics[0].choices", "every field"),
    ([_field(choices=[str(k) for k in range(21)])], "demographics[0].choices", "at most 20"),
    ([_field(name="sex", choices=["F", "M"])], "demographics[0].choices", "BIDS"),
    ([_field(label="")], "demographics[0].label", "non-empty"),
    ([_field(name=f"f{k}") for k in range(13)], "demographics", "at most 12"),
])
def test_a_bad_field_names_the_file_the_key_and_the_problem(demographics, key, what):
    raw = copy.deepcopy(PAPER.to_dict())
    raw["demographics"] = demographics
    with pytest.raises(InputError) as err:
        parse_protocol(raw, "bad.toml")
    msg = str(err.value)
    assert msg.startswith(f"bad.toml: {key}") and what in msg
    assert "\n" not in msg
