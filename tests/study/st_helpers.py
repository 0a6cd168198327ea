"""Helpers for the study tests: small protocols as dicts and as TOML text."""

import copy
import tomllib

from study.protocol import PAPER


def paper_dict():
    return tomllib.loads(PAPER.read_text())


def tiny_dict(duration=0.3, ramp=0.1):
    raw = copy.deepcopy(paper_dict())
    raw["study"]["name"] = "tiny"
    raw["study"]["duration"] = duration
    raw["study"]["ramp"] = ramp
    return raw


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    return repr(float(v)) if isinstance(v, float) else str(v)


def to_toml(raw: dict) -> str:
    """Enough TOML for a protocol dict: tables, sub-tables, arrays of tables."""
    lines = []
    for section, body in raw.items():
        if isinstance(body, list):
            for item in body:
                lines.append(f"[[{section}]]")
                lines += [f"{k} = {_toml_value(v)}" for k, v in item.items()]
            continue
        flat = {k: v for k, v in body.items() if not isinstance(v, dict) or section == "study"}
        if flat:
            lines.append(f"[{section}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in flat.items()]
        for k, v in body.items():
            if isinstance(v, dict) and section != "study":
                lines.append(f"[{section}.{k}]")
                lines += [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"
