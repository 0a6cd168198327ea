"""The one config layer (lqrl.config): every refusal one line with the file, the key path as TOML
names it and what was expected, whatever the file holds; the pydantic error kinds it words are
the ones pydantic reports (a pydantic upgrade that renames them fails here, not in a lab)."""

from typing import Annotated

import pytest
from pydantic import AfterValidator, Field

from lqrl.config import Refused, Table, check, either, key_path, load
from lqrl.errors import InputError


def _even(x: int) -> int:
    if x % 2:
        raise Refused(f"expected an even number, got {x}")
    return x


class Inner(Table):
    x: list[float]
    n: Annotated[int, AfterValidator(_even)] = 0
    flag: bool = False


class Outer(Table):
    name: Annotated[str, Field(min_length=1, max_length=8)] = "x"
    size: Annotated[float, Field(gt=0)] = 1.0
    rows: dict[str, Inner] = {}
    items: list[Inner] = []
    value: either(lambda v: "table" if isinstance(v, dict) else "number",
                  number=float, table=dict[str, float]) = 0.0


def _message(raw) -> str:
    with pytest.raises(InputError) as err:
        check(Outer, raw, "my.toml")
    message = str(err.value)
    assert "\n" not in message and len(message) <= 500
    return message


@pytest.mark.parametrize("raw, says", [
    ({"rows": {"global": {"x": [1.0, "a"]}}}, "my.toml: rows.global.x[1]: expected a number, "
                                             "got 'a'"),
    ({"rows": {"a b": {"x": [], "y": 1}}}, 'my.toml: rows."a b".y: unknown key; allowed here: '
                                           "flag, n, x"),
    ({"items": [{"x": [], "flag": 1}]}, "my.toml: items[0].flag: expected true or false, got 1"),
    ({"items": [{"x": [], "n": 1.0}]}, "my.toml: items[0].n: expected a whole number, got 1.0"),
    ({"items": [{"x": [], "n": 3}]}, "my.toml: items[0].n: expected an even number, got 3"),
    ({"items": [{}]}, "my.toml: items[0].x: missing"),
    ({"size": 0}, "my.toml: size: must be > 0, got 0"),
    ({"size": float("nan")}, "my.toml: size: must be finite"),
    ({"name": ""}, "my.toml: name: expected a non-empty string"),
    ({"name": "x" * 9}, "my.toml: name: expected at most 8 characters, got 9"),
    ({"rows": []}, "my.toml: rows: expected a table, got []"),
    ({"items": {}}, "my.toml: items: expected a list, got {}"),
    ({"value": "v"}, "my.toml: value: expected a number, got 'v'"),
    ({"value": {"k": "v"}}, "my.toml: value.k: expected a number, got 'v'"),
    ({"\n": 1}, 'my.toml: "\\n": unknown key'),
    ([1], "my.toml: expected a table, got [1]"),
    ({"size": "big", "name": 3}, "(and 1 more)"),
    ({"rows": {"x": {"x": ["y" * 500]}}}, "got 'yyyyyyyy"),
])
def test_a_refusal_names_the_file_the_key_path_and_what_was_expected(raw, says):
    assert says in _message(raw)


def test_an_unknown_key_is_named_before_what_its_typo_left_missing():
    assert _message({"items": [{"xx": [1.0]}]}).startswith("my.toml: items[0].xx: unknown key")


def test_a_value_is_echoed_cut_short():
    assert len(_message({"rows": {"x": {"x": ["y" * 500]}}})) < 140


def test_key_paths_are_written_as_toml_writes_keys():
    assert key_path(("tasks", "global", "theta0")) == "tasks.global.theta0"
    assert key_path(("questionnaire", 1, "reverse")) == "questionnaire[1].reverse"
    assert key_path(("tasks", "my task")) == 'tasks."my task"'


def test_a_file_that_is_not_toml_or_cannot_be_read_is_one_line(tmp_path):
    with pytest.raises(InputError, match="cannot read the thing file: not found"):
        load(Outer, tmp_path / "none.toml", "thing")
    (tmp_path / "bad.toml").write_text("[a\n")
    with pytest.raises(InputError, match="bad.toml: not valid TOML"):
        load(Outer, tmp_path / "bad.toml", "thing")
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe")
    with pytest.raises(InputError, match="not UTF-8"):
        load(Outer, tmp_path / "bin.toml", "thing")
    (tmp_path / "ok.toml").write_text('name = "a"\n[rows.r]\nx = [1, 2.5]\n')
    assert load(Outer, tmp_path / "ok.toml", "thing").rows["r"].x == [1.0, 2.5]
