"""Section 6's numbers: the simulations' records (``study.scenarios``) as tables.

Each summary is a DataFrame with one row per condition (per hidden weight × condition for the
sweep), made from the runs' samples by ``analysis.cost`` and ``analysis.metrics``:

- best case (Section 6.1, Fig. 3), per strategy: the final trajectory error (RMS distance of
  ξ(θ_final) from ξ(θ*) in joint space), ‖θ_final − θ*‖, the person's effort ∫‖u_h‖ dt and
  the median time of one trajectory update;
- wrong observation model (Section 6.2, Fig. 4), per condition: the total cost J(θ*) (Eq. 2)
  and the number of corrections; and, as the paper fixes no person's gains, the same for each
  simulated person of ``kitchen.PEOPLE`` (``summarise_sensitivity``);
- wrong hypothesis space (Section 6.3, Fig. 5), the same per hidden weight and condition.

``as_json`` gives the nested form that ``lqrl-study simulate --json`` prints and the .json file
holds; ``table`` the .csv file's (and the terminal's) table.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis import labels, metrics
from analysis.cost import total_cost
from lqrl.errors import InputError
from study.scenarios import best_case, hypothesis_space, observation_model
from study.scenarios.common import Q_ARM, R_ARM, THRESHOLD, rms_error

SCENARIOS = ("best-case", "observation-model", "hypothesis-space")


def summarise_best_case(runs) -> pd.DataFrame:
    """Section 6.1 per strategy (index ``strategy``)."""
    rows = {name: {
        "final_trajectory_error": rms_error(r.extras["learned"], r.extras["correct"]),
        "final_parameter_error": metrics.final_parameter_error(r.samples, r.theta_star),
        "human_effort": metrics.human_effort(r.samples),
        "update_us_median": float(np.median(r.extras["update_seconds"]) * 1e6),
    } for name, r in runs.items()}
    return pd.DataFrame.from_dict(rows, orient="index").rename_axis("strategy")


def _cost_and_corrections(r) -> dict:
    return {"total_cost": total_cost(r.samples, Q_ARM, R_ARM),
            "corrections": metrics.corrections(r.samples, THRESHOLD)}


def summarise_observation_model(runs, sensitivity: pd.DataFrame | None = None) -> pd.DataFrame:
    """Section 6.2 per condition (index ``condition``): total_cost, corrections; the person
    sensitivity table (``summarise_sensitivity``), if given, rides along in ``attrs``."""
    rows = {c: _cost_and_corrections(r) for c, r in runs.items()}
    summary = pd.DataFrame.from_dict(rows, orient="index").rename_axis("condition")
    if sensitivity is not None:
        summary.attrs["sensitivity"] = sensitivity
    return summary


def summarise_sensitivity(rows) -> pd.DataFrame:
    """Section 6.2 per simulated person × condition, from ``observation_model.sensitivity``'s
    (person, runs) pairs: the person's settings (kp, kv, engage, release), condition,
    total_cost, corrections; one row per run, people in the given order."""
    return pd.DataFrame([{**person.as_dict(), "condition": c, **_cost_and_corrections(r)}
                         for person, runs in rows for c, r in runs.items()])


def summarise_hypothesis_space(rows) -> pd.DataFrame:
    """Section 6.3: hidden_weight, condition, total_cost, corrections; one row per run."""
    return pd.DataFrame([{"hidden_weight": float(r.extras["hidden_weight"]), "condition": c,
                          **_cost_and_corrections(r)}
                         for row in rows for c, r in row.items()])


def as_json(scenario: str, summary: pd.DataFrame) -> dict:
    """The summary as `simulate --json` prints it: {"strategies": {name: {...}}}, for the
    observation model also {"sensitivity": [{"person": {kp, kv, engage, release}, condition:
    total cost, ...}, ...]} when the summary carries it, or for the sweep
    {"sweep": [{"hidden_weight": w, condition: {...}, ...}, ...]}."""
    if scenario != "hypothesis-space":
        out = {"strategies": summary.to_dict(orient="index")}
        if "sensitivity" in summary.attrs:
            out["sensitivity"] = _sensitivity_json(summary.attrs["sensitivity"])
        return out
    sweep = []
    for w, runs in summary.groupby("hidden_weight", sort=False):
        entry = {"hidden_weight": float(w)}
        entry.update(runs.drop(columns="hidden_weight").set_index("condition")
                     .to_dict(orient="index"))
        sweep.append(entry)
    return {"sweep": sweep}


def _sensitivity_json(sens: pd.DataFrame) -> list[dict]:
    person = ["kp", "kv", "engage", "release"]
    return [{"person": {k: float(v) for k, v in zip(person, key, strict=True)},
             **{c: float(v) for c, v in zip(runs["condition"], runs["total_cost"], strict=True)}}
            for key, runs in sens.groupby(person, sort=False)]


def table(scenario: str, summary: pd.DataFrame) -> pd.DataFrame:
    """The table of the .csv file: labelled rows, units in the column names; the observation
    model's costs also as a percentage of Share's; the sweep one row per hidden weight."""
    if scenario == "best-case":
        t = summary.rename(columns={"final_trajectory_error": "final_trajectory_error_rad",
                                    "human_effort": "human_effort_Nms"}).reset_index()
        t["strategy"] = t["strategy"].map(labels.strategy)
        return t
    if scenario == "observation-model":
        t = summary.reset_index()
        t.insert(2, "percent_of_share", 100 * t["total_cost"] / summary.at["share", "total_cost"])
        t["condition"] = t["condition"].map(labels.CONDITION)
        return t
    conditions = [c for c in labels.CONDITION if c in set(summary["condition"])]
    wide = summary.pivot(index="hidden_weight", columns="condition",
                         values=["total_cost", "corrections"])
    columns = {f"{c}_{k}": wide[(k, c)] for c in conditions for k in ("total_cost", "corrections")}
    return pd.DataFrame(columns).rename_axis("hidden_weight_rad").reset_index()


#: the figures (file stems) each scenario draws
FIGURES = {"best-case": ("best_case", "best_case_learning"),
           "observation-model": ("observation_model",),
           "hypothesis-space": ("hypothesis_space",)}


def simulate(scenario: str, seed: int = 0, **small) -> tuple[pd.DataFrame, dict]:
    """Run ``scenario``; returns (its summary, its figures by file stem). ``small`` shortens
    runs (tests): best-case ``duration``; observation-model ``people``; hypothesis-space
    ``weights``."""
    from analysis.section6 import figures  # matplotlib: only when drawing

    if scenario == "best-case":
        runs = best_case.run(seed=seed, **small)
        return summarise_best_case(runs), {"best_case": figures.figure_best_case(runs),
                                           "best_case_learning": figures.figure_learning(runs)}
    if scenario == "observation-model":
        from study.scenarios.kitchen import DEFAULT_PERSON, Kitchen

        kitchen = Kitchen()
        by_person = dict(observation_model.sensitivity(seed=seed, kitchen=kitchen, **small))
        runs = by_person.get(DEFAULT_PERSON) or observation_model.run(seed=seed, kitchen=kitchen)
        summary = summarise_observation_model(runs, summarise_sensitivity(by_person.items()))
        return summary, {"observation_model": figures.figure_observation_model(
            runs, summary, kitchen.stove)}
    if scenario == "hypothesis-space":
        summary = summarise_hypothesis_space(hypothesis_space.run(seed=seed, **small))
        return summary, {"hypothesis_space": figures.figure_hypothesis_space(summary)}
    raise InputError(f"unknown scenario {scenario!r}; choose {', '.join(SCENARIOS[:-1])} or "
                     f"{SCENARIOS[-1]}")
