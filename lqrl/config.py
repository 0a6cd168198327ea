"""The one reader of the files a person writes (the protocol, the wrist model, the power design).

Each file has a typed definition (pydantic models derived from ``Table``); ``load`` reads the
TOML and ``check`` validates parsed data against that definition, and any refusal becomes one
line of ``InputError`` naming the file, the key path and what was expected::

    my.toml: tasks.global.theta0: expected 7 numbers, got 6

``Table`` allows no unknown key (the message lists those allowed) and converts nothing: a string
is not a number, 1 is not true, a float is not a whole number, and numbers are finite. A
definition's own rules raise ``Refused``, optionally naming the key under the value they check.
What a person wrote is echoed escaped and cut short (``shown``). The definition also gives the
file's JSON Schema (``schema``), which editors use to check a file while it is typed.
"""

from __future__ import annotations

import json
import re
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, ClassVar, TypeVar, Union

from pydantic import BaseModel, ConfigDict, Discriminator, Tag, ValidationError, model_validator

from lqrl.errors import InputError, one_line

M = TypeVar("M", bound=BaseModel)
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")  # a TOML key written without quotes
_KIND = "\x00kind:"  # marks ``either``'s kinds in a location: not a key of the file


class Table(BaseModel):
    """A table of a file a person writes: its keys are the fields, nothing else."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)
    #: what a key of this table is, in the message for one it does not have
    unknown_words: ClassVar[str] = "unknown key"

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        if isinstance(data, dict):
            allowed = {f.alias or name for name, f in cls.model_fields.items()}
            for key in data:
                if key not in allowed:
                    raise Refused(f"{cls.unknown_words}; allowed here: "
                                  f"{', '.join(sorted(allowed))}", key)
        return data


class Refused(ValueError):
    """A definition's rule refusing a value: ``what`` is expected, at ``at`` (keys and indices
    under the value the rule checks; none: the value itself)."""

    def __init__(self, what: str, *at: str | int):
        super().__init__(what)
        self.at = at


def either(pick: Callable[[Any], str], **kinds: Any) -> Any:
    """A value of one of several ``kinds`` (say a number, or a table of them), the kind chosen
    by ``pick(value)``: a refusal is that kind's alone, at the value's own key."""
    members = tuple(Annotated[kind, Tag(_KIND + name)] for name, kind in kinds.items())
    return Annotated[Union[members], Discriminator(lambda value: _KIND + pick(value))]  # noqa: UP007


def shown(value: Any, limit: int = 80) -> str:
    """``value`` as a person wrote it, one printable line of at most ``limit`` characters."""
    return one_line(repr(value), limit)


def key_path(loc: tuple) -> str:
    """A location as TOML names it: ``tasks.global.theta0``, ``questionnaire[1].reverse``; a
    key that is not a bare TOML key is quoted (``tasks."my task"``), escaped to one line."""
    out = ""
    for part in loc:
        if isinstance(part, str) and part.startswith(_KIND):
            continue
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            name = part if _BARE_KEY.fullmatch(part) else json.dumps(part, ensure_ascii=False)
            out += ("." if out else "") + one_line(name, 130)
    return out


def _number(bound: Any) -> str:
    return f"{bound:g}" if isinstance(bound, int | float) else str(bound)


def _what(error: dict) -> tuple[tuple, str]:
    """(location, what was expected) of one pydantic error, in the words of these files."""
    kind, ctx, loc = error["type"], error.get("ctx") or {}, tuple(error["loc"])
    value = error.get("input")
    got = shown(value)
    cause = ctx.get("error")
    if isinstance(cause, Refused):
        return loc + cause.at, str(cause)
    words = {
        "missing": "missing",
        "finite_number": "must be finite",
        "float_type": f"expected a number, got {got}",
        "int_type": f"expected a whole number, got {got}",
        "bool_type": f"expected true or false, got {got}",
        "string_type": f"expected a string, got {got}",
        "list_type": f"expected a list, got {got}",
        "dict_type": f"expected a table, got {got}",
        "model_type": f"expected a table, got {got}",
        "literal_error": f"expected one of {ctx.get('expected')}, got {got}",
        "greater_than": f"must be > {_number(ctx.get('gt'))}, got {got}",
        "greater_than_equal": f"must be >= {_number(ctx.get('ge'))}, got {got}",
        "less_than_equal": f"must be at most {_number(ctx.get('le'))}, got {got}",
        "too_short": f"expected at least {ctx.get('min_length')}, got "
                     f"{ctx.get('actual_length')}",
        "too_long": f"expected at most {ctx.get('max_length')}, got "
                    f"{ctx.get('actual_length')}",
        "string_too_short": "expected a non-empty string",
        "string_too_long": f"expected at most {ctx.get('max_length')} characters, got "
                           f"{len(value) if isinstance(value, str) else '?'}",
    }
    if kind in words:
        return loc, words[kind]
    if cause is not None:  # a plain ValueError of a rule
        return loc, str(cause)
    return loc, error["msg"][:1].lower() + error["msg"][1:]


def describe(exc: ValidationError, source: str) -> str:
    """The one line for a refused file: the first of its errors (unknown keys first: a typo
    also leaves a key missing), with how many more there are."""
    errors = sorted(exc.errors(include_url=False),
                    key=lambda e: not (isinstance((e.get("ctx") or {}).get("error"), Refused)
                                       and str(e["ctx"]["error"]).startswith("unknown ")))
    loc, what = _what(errors[0])
    path = key_path(loc)
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return one_line(f"{source}: {path + ': ' if path else ''}{what}{more}", 500)


def check(model: type[M], raw: Any, source: str, context: dict | None = None) -> M:
    """``raw`` (parsed TOML or JSON) as ``model``; ``InputError`` naming ``source``, the key
    path and what was expected. ``context`` reaches the model's validators (pydantic's
    validation context), for rules that depend on another part of the file."""
    try:
        return model.model_validate(raw, context=context)
    except ValidationError as exc:
        raise InputError(describe(exc, source)) from None


def read_toml(path: str | Path, what: str) -> dict:
    """The parsed TOML file at ``path`` (``what`` it is, for the messages): one line of
    ``InputError`` if it cannot be read or is not TOML."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: cannot read the {what} file: not found") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: cannot read the {what} file: not UTF-8 text") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read the {what} file ({exc.strerror})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML ({one_line(str(exc))})") from None
    except RecursionError:
        raise InputError(f"{path}: not valid TOML (nested too deeply)") from None


def load(model: type[M], path: str | Path, what: str, context: dict | None = None) -> M:
    """The TOML file at ``path`` as ``model`` (``read_toml``, then ``check``)."""
    return check(model, read_toml(path, what), str(path), context)


def schema(model: type[BaseModel], title: str) -> str:
    """``model``'s JSON Schema as the text committed to the docs. Declared draft-07, which the
    TOML editors' checkers read (Taplo / Even Better TOML): pydantic's schema uses nothing
    later but ``$defs``, which a ``$ref`` reaches as a JSON pointer. A default of None (an
    option left to its strategy's own default) is left out: TOML has no null."""
    def clean(node: Any) -> Any:
        if isinstance(node, dict):
            return {k: clean(v) for k, v in node.items() if not (k == "default" and v is None)}
        return [clean(v) for v in node] if isinstance(node, list) else node

    doc = {"$schema": "http://json-schema.org/draft-07/schema#",
           **clean(model.model_json_schema()), "title": title}
    return json.dumps(doc, indent=2, ensure_ascii=False) + "\n"
