"""``lqrl-study simulate best-case|observation-model|hypothesis-space``: the paper's Section 6.

Runs the scenario (``study.scenarios``), turns its records into numbers with
``analysis.metrics``, writes figures (PNG) and the table (CSV) to the output folder (default
data/simulations/), prints the table, and with ``--json`` prints only one JSON object.
"""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from analysis import labels, metrics
from analysis.figures import plt, render, write_atomic
from lqrl.errors import InputError
from study.scenarios import best_case, hypothesis_space, observation_model
from study.scenarios.common import Q_ARM, R_ARM, THRESHOLD, rms_error

CONDITION_LABEL = {"share": "Share", "lqrl_ideal": "LQR+L, Ideal", "lqrl_actual": "LQR+L, Actual"}
CONDITION_COLOR = {"share": labels.COLORS["share"], "lqrl_ideal": labels.COLORS["lqrl"],
                   "lqrl_actual": "#c44e52"}


def _out_dir(path: str | None) -> Path:
    out = Path("data/simulations" if path is None else path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".probe.")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(
            f"cannot write to the output folder {str(out)!r} ({exc.strerror or exc}); "
            "pass a writable folder with --out"
        ) from None
    return out


# -- numbers ---------------------------------------------------------------------------------
def summarise_best_case(runs) -> dict:
    out = {}
    for name, r in runs.items():
        s = r.samples
        out[name] = {
            "final_trajectory_error": rms_error(r.extras["learned"], r.extras["correct"]),
            "final_parameter_error": metrics.final_parameter_error(s, r.theta_star),
            "human_effort": metrics.human_effort(s),
            "update_us_median": float(np.median(r.extras["update_seconds"]) * 1e6),
        }
    return {"strategies": out}


def _cost_and_corrections(r) -> dict:
    return {"total_cost": metrics.total_cost(r.samples, Q_ARM, R_ARM),
            "corrections": metrics.corrections(r.samples, THRESHOLD)}


def summarise_observation_model(runs) -> dict:
    return {"strategies": {c: _cost_and_corrections(r) for c, r in runs.items()}}


def summarise_hypothesis_space(rows) -> dict:
    sweep = []
    for row in rows:
        entry = {"hidden_weight": next(iter(row.values())).extras["hidden_weight"]}
        entry.update({c: _cost_and_corrections(r) for c, r in row.items()})
        sweep.append(entry)
    return {"sweep": sweep}


# -- tables ----------------------------------------------------------------------------------
def table_rows(scenario: str, result: dict) -> tuple[list[str], list[list]]:
    if scenario == "best-case":
        head = ["strategy", "final_trajectory_error_rad", "final_parameter_error",
                "human_effort_Nms", "update_us_median"]
        rows = [[labels.strategy(n), v["final_trajectory_error"], v["final_parameter_error"],
                 v["human_effort"], v["update_us_median"]] for n, v in result["strategies"].items()]
        return head, rows
    if scenario == "observation-model":
        share = result["strategies"]["share"]["total_cost"]
        head = ["condition", "total_cost", "percent_of_share", "corrections"]
        rows = [[CONDITION_LABEL[c], v["total_cost"], 100 * v["total_cost"] / share,
                 v["corrections"]] for c, v in result["strategies"].items()]
        return head, rows
    conditions = [c for c in CONDITION_LABEL if c in result["sweep"][0]]
    head = ["hidden_weight_rad"] + [f"{c}_{k}" for c in conditions
                                    for k in ("total_cost", "corrections")]
    rows = [[e["hidden_weight"]] + [e[c][k] for c in conditions
                                    for k in ("total_cost", "corrections")]
            for e in result["sweep"]]
    return head, rows


def _csv(head, rows) -> bytes:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(head)
    for row in rows:
        w.writerow([f"{v:.6g}" if isinstance(v, float) else v for v in row])
    return buf.getvalue().encode()


def _print_table(title: str, head, rows) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    for h in head:
        table.add_column(h, justify="left" if h in ("strategy", "condition") else "right")
    for row in rows:
        table.add_row(*[f"{v:.4g}" if isinstance(v, float) else str(v) for v in row])
    Console().print(table)


# -- figures (the paper's style: one panel per quantity, strategies by colour) -----------------
def _error_panels(runs, error_ax, other_ax, other):
    """Each run's trajectory error ‖ξ(θ*) − ξ‖ over time on ``error_ax`` (with the legend), and
    ``other(run)`` over time on ``other_ax``, in the strategy's colour."""
    for name, r in runs.items():
        t, c = r.samples["t"], labels.COLORS[name]
        err = np.linalg.norm((r.samples["xi_star"] - r.samples["xi"])[:, :2], axis=1)
        error_ax.plot(t, err, color=c, label=labels.strategy(name))
        other_ax.plot(t, other(r), color=c)
    error_ax.set(xlabel="time (s)", ylabel="‖ξ(θ*) − ξ‖ (rad)", title="Trajectory error")
    error_ax.legend(fontsize=7, frameon=False)


def figure_best_case(runs):
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.9))
    first = next(iter(runs.values()))
    ax = axes[0]
    ax.plot(first.extras["correct"][:, 0], first.extras["correct"][:, 1], color="black", lw=2,
            label="correct ξ(θ*)")
    ax.plot(first.extras["initial"][:, 0], first.extras["initial"][:, 1], color="black", lw=1,
            ls=":", label="initial ξ(θ0)")
    for name, r in runs.items():
        ax.plot(r.extras["learned"][:, 0], r.extras["learned"][:, 1], lw=1.2,
                color=labels.COLORS[name], label=f"{labels.strategy(name)}, learned")
    ax.set(xlabel="q1 (rad)", ylabel="q2 (rad)", title="Learned trajectory (joint space)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7, frameon=False, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)
    _error_panels(runs, axes[1], axes[2], lambda r: np.linalg.norm(r.samples["u_h"], axis=1))
    axes[2].set(xlabel="time (s)", ylabel="‖u_h‖ (N·m)", title="Human effort")
    names = list(runs)
    med = [float(np.median(runs[n].extras["update_seconds"])) * 1e3 for n in names]
    axes[3].bar([labels.strategy(n) for n in names], med,
                color=[labels.COLORS[n] for n in names])
    axes[3].set_yscale("log")
    axes[3].set(ylabel="update time (ms, median)", title="Trajectory update time")
    for i, v in enumerate(med):
        axes[3].text(i, v, f"{v:.3g} ms", ha="center", va="bottom", fontsize=7)
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.32, top=0.9, wspace=0.38)
    return fig


def figure_learning(runs):
    """Fig. 2: the arm's hand path (top view) with the person's pushes, and the errors of the
    trajectory and the parameters over time (Deform does not learn θ)."""
    arm = _arm()
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
    ax = axes[0]
    first = next(iter(runs.values()))
    ax.plot(*arm.fk(first.extras["correct"]).T, color="black", lw=2, label="correct")
    ax.plot(*arm.fk(first.extras["initial"]).T, color="black", lw=1, ls=":", label="initial")
    lq = runs.get("lqrl", first)
    s = lq.samples
    ax.plot(*arm.fk(s["q"]).T, color=labels.COLORS["lqrl"], lw=1, label="LQR+L, robot")
    q0 = s["q"][0]
    elbow = arm.fk(np.array([q0[0], 0.0])) * arm.l1 / (arm.l1 + arm.l2)
    ax.plot([0, elbow[0], arm.fk(q0)[0]], [0, elbow[1], arm.fk(q0)[1]], "o-", color="#444444",
            lw=3, ms=4, label="arm at start")
    for k in range(0, len(s), max(1, len(s) // 40)):
        u = s["u_h"][k]
        if np.dot(u, u) > 1e-4:  # the push as a hand force, F = J⁻ᵀ u_h
            f = np.linalg.solve(arm.jacobian(s["q"][k]).T, u)
            p = arm.fk(s["q"][k])
            ax.annotate("", p + 0.05 * f, p, arrowprops={"arrowstyle": "->", "color": "#c44e52",
                                                         "lw": 0.8})
    ax.set(xlabel="x (m)", ylabel="y (m)", title="Hand path and pushes (LQR+L)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7, frameon=False, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)
    _error_panels(runs, axes[1], axes[2],
                  lambda r: np.linalg.norm(r.samples["theta"] - r.theta_star, axis=1))
    axes[2].set(xlabel="time (s)", ylabel="‖θ − θ*‖", title="Parameter error")
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.3, top=0.9, wspace=0.32)
    return fig


def figure_observation_model(runs, result):
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4))
    from study.scenarios.kitchen import PICK, PLACE, USER

    r0 = next(iter(runs.values()))
    arm = _arm()
    ax = axes[0]
    t = r0.samples["t"]
    ax.plot(*arm.fk(r0.samples["xi_star"][:, :2]).T, color="black", lw=2, label="correct")
    initial = r0.strategy.family.sample(r0.strategy.theta0, t[::10])[:, :2]
    ax.plot(*arm.fk(initial).T, color="black", ls=":", lw=1, label="initial")
    for c, r in runs.items():
        ax.plot(*arm.fk(r.samples["q"]).T, color=CONDITION_COLOR[c], lw=1.2,
                label=CONDITION_LABEL[c])
    stove = r0.extras.get("stove")
    if stove is not None:
        ax.add_patch(plt.Circle(stove, 0.06, color="#d62728", alpha=0.3))
        ax.text(*stove, "stove", ha="center", va="center", fontsize=7)
    ax.plot(*PICK, "ks", ms=4)
    ax.plot(*PLACE, "k^", ms=4)
    ax.plot(*USER, "o", color="#555555", ms=8)
    ax.text(USER[0], USER[1] + 0.05, "person", ha="center", fontsize=7)
    ax.set(xlabel="x (m)", ylabel="y (m)", title="Kitchen task (top view)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7, frameon=False, loc="lower left")
    for c, r in runs.items():
        s = r.samples
        axes[1].plot(s["t"], np.cumsum(metrics.loss(s, Q_ARM, R_ARM)) * np.median(np.diff(s["t"])),
                     color=CONDITION_COLOR[c], label=CONDITION_LABEL[c])
    axes[1].set(xlabel="time (s)", ylabel="cost so far", title="Cost J(θ*) over the task")
    axes[1].legend(fontsize=7, frameon=False)
    names = list(result["strategies"])
    costs = [result["strategies"][c]["total_cost"] for c in names]
    axes[2].bar([CONDITION_LABEL[c] for c in names], costs,
                color=[CONDITION_COLOR[c] for c in names])
    for i, v in enumerate(costs):
        axes[2].text(i, v, f"{100 * v / costs[0]:.0f} %", ha="center", va="bottom", fontsize=7)
    axes[2].set(ylabel="total cost", title="Total cost (Eq. 2)")
    axes[2].tick_params(axis="x", labelsize=7)
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.15, top=0.88, wspace=0.35)
    return fig


def figure_hypothesis_space(result):
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    w = [e["hidden_weight"] for e in result["sweep"]]
    for c in CONDITION_LABEL:
        if c not in result["sweep"][0]:
            continue
        for ax, key in zip(axes, ("total_cost", "corrections"), strict=True):
            ax.plot(w, [e[c][key] for e in result["sweep"]], "o-", color=CONDITION_COLOR[c],
                    label=CONDITION_LABEL[c], ms=3)
    axes[0].set(xlabel="hidden feature weight w_u (rad)", ylabel="total cost",
                title="Total cost")
    axes[1].set(xlabel="hidden feature weight w_u (rad)", ylabel="corrections",
                title="Number of corrections")
    axes[0].legend(fontsize=7, frameon=False)
    fig.subplots_adjust(left=0.08, right=0.99, bottom=0.16, top=0.88, wspace=0.3)
    return fig


def _arm():
    from hardware.arm import PlanarArm

    return PlanarArm()


# -- the command -----------------------------------------------------------------------------
def simulate(scenario: str, seed: int = 0, **small) -> tuple[dict, dict]:
    """Run ``scenario``; returns (JSON result, figures by file stem). ``small`` shortens runs
    (tests): best-case ``duration``; hypothesis-space ``weights``."""
    if scenario == "best-case":
        runs = best_case.run(seed=seed, **small)
        result = summarise_best_case(runs)
        return result, {"best_case": figure_best_case(runs),
                        "best_case_learning": figure_learning(runs)}
    if scenario == "observation-model":
        from study.scenarios.kitchen import Kitchen

        kitchen = Kitchen()
        runs = observation_model.run(seed=seed, kitchen=kitchen, **small)
        for r in runs.values():
            r.extras["stove"] = kitchen.stove
        result = summarise_observation_model(runs)
        return result, {"observation_model": figure_observation_model(runs, result)}
    if scenario == "hypothesis-space":
        rows = hypothesis_space.run(seed=seed, **small)
        result = summarise_hypothesis_space(rows)
        return result, {"hypothesis_space": figure_hypothesis_space(result)}
    raise InputError(
        f"unknown scenario {scenario!r}; choose best-case, observation-model or hypothesis-space"
    )


def run(args) -> int:
    out = _out_dir(args.out)
    result, figures = simulate(args.scenario, seed=args.seed)
    stem = args.scenario.replace("-", "_")
    head, rows = table_rows(args.scenario, result)
    write_atomic(out / f"{stem}.csv", _csv(head, rows))
    write_atomic(out / f"{stem}.json", json.dumps(result, indent=2).encode())
    for name, fig in figures.items():
        write_atomic(out / f"{name}.png", render(fig)["png"])
    if args.json:
        print(json.dumps(result))
    else:
        _print_table(f"Section 6: {args.scenario} (seed {args.seed}) → {out}", head, rows)
    return 0
