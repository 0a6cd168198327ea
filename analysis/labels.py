"""How the analysis names things for people: strategies, tasks, measures, joints."""

from __future__ import annotations

STRATEGY = {"lqrl": "LQR+L", "share": "Share", "deform": "Deform", "impedance": "Impedance",
            "replan": "Replan"}
TASK = {"global": "global", "local": "local", "timing": "timing", "training": "training"}
MEASURE = {"cost": "Total cost", "interaction_time": "Interaction time (s)",
           "smoothness": "Smoothness (SPARC)", "final_parameter_error": "Final ‖θ − θ*‖"}
MEASURE_SHORT = {"cost": "cost", "interaction_time": "interaction time",
                 "smoothness": "smoothness", "final_parameter_error": "final parameter error"}
JOINTS = {"wrist": ("PS", "FE", "RU")}
COLORS = {"share": "#8c8c8c", "deform": "#4c72b0", "lqrl": "#dd8452", "impedance": "#55a868",
          "replan": "#8172b3"}
#: Section 6.2-6.3's conditions: Share, and LQR+L with the person it assumes (ideal) or the one
#: of the scenario (actual)
CONDITION = {"share": "Share", "lqrl_ideal": "LQR+L, Ideal", "lqrl_actual": "LQR+L, Actual"}
CONDITION_COLORS = {"share": COLORS["share"], "lqrl_ideal": COLORS["lqrl"],
                    "lqrl_actual": "#c44e52"}


def strategy(name: str) -> str:
    return STRATEGY.get(name, name)


def task(name: str, tasks: list[str] | None = None) -> str:
    """"Task 1 (global)" by the task's place among the recorded tasks."""
    label = TASK.get(name, name)
    if tasks and name in tasks:
        return f"Task {tasks.index(name) + 1} ({label})"
    return label


def joint(family: str, index: int) -> str:
    names = JOINTS.get(family)
    return names[index] if names and index < len(names) else f"q{index + 1}"


def color(name: str, k: int = 0) -> str:
    return COLORS.get(name, f"C{k}")


def missing(x) -> bool:
    """No number: None, or NaN (an undefined statistic in a results table)."""
    return x is None or x != x


def stars(p: float | None, alpha: float = 0.05) -> str:
    """The paper's marker: one asterisk for p < .05 (Fig. 8, Table 1)."""
    return "*" if not missing(p) and p < alpha else ""


def apa(x: float | None, digits: int = 2) -> str:
    """A number without the leading zero below 1 (".42", "-.07", "1.38"); "–" for none."""
    if missing(x):
        return "–"
    text = f"{x:.{digits}f}"
    if abs(x) < 1 and text.lstrip("-").startswith("0."):
        text = text.replace("0.", ".", 1)
    return text


def p_text(p: float | None) -> str:
    """APA-style p: "p < .001", "p = .042"."""
    if missing(p):
        return "p = n/a"
    if p < 0.001:
        return "p < .001"
    return f"p = {apa(p, 3)}"
