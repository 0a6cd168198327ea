"""Section 6's figures, from the scenarios' runs (``study.scenarios``) and their summaries
(``analysis.section6.summary``): the paper's style, one panel per quantity, strategies by colour.

Angles are the 2-DoF arm's joint angles (rad); hand positions come from its forward kinematics
(``hardware.robots.arm.PlanarArm``, the arm the scenarios simulate).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from analysis import labels
from analysis.cost import cumulative_cost
from analysis.plotting import plt
from hardware.robots.arm import PlanarArm
from study.scenarios.common import Q_ARM, R_ARM
from study.scenarios.kitchen import PICK, PLACE, STOVE_RADIUS, USER


def _error_panels(runs, error_ax, other_ax, other):
    """Each run's trajectory error ‖ξ(θ*) − ξ‖ over time on ``error_ax`` (with the legend), and
    ``other(run)`` over time on ``other_ax``, in the strategy's colour."""
    for name, r in runs.items():
        t, c = r.samples["t"], labels.color(name)
        err = np.linalg.norm((r.samples["xi_star"] - r.samples["xi"])[:, :2], axis=1)
        error_ax.plot(t, err, color=c, label=labels.strategy(name))
        other_ax.plot(t, other(r), color=c)
    error_ax.set(xlabel="time (s)", ylabel="‖ξ(θ*) − ξ‖ (rad)", title="Trajectory error")
    error_ax.legend(fontsize=7, frameon=False)


def figure_best_case(runs):
    """Fig. 3 (Section 6.1): each strategy's learned trajectory in joint space against the
    correct and the initial one, the trajectory error and the person's torque over time, and
    the median time of one trajectory update (log scale)."""
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.9))
    first = next(iter(runs.values()))
    ax = axes[0]
    ax.plot(first.extras["correct"][:, 0], first.extras["correct"][:, 1], color="black", lw=2,
            label="correct ξ(θ*)")
    ax.plot(first.extras["initial"][:, 0], first.extras["initial"][:, 1], color="black", lw=1,
            ls=":", label="initial ξ(θ0)")
    for name, r in runs.items():
        ax.plot(r.extras["learned"][:, 0], r.extras["learned"][:, 1], lw=1.2,
                color=labels.color(name), label=f"{labels.strategy(name)}, learned")
    ax.set(xlabel="q1 (rad)", ylabel="q2 (rad)", title="Learned trajectory (joint space)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7, frameon=False, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)
    _error_panels(runs, axes[1], axes[2], lambda r: np.linalg.norm(r.samples["u_h"], axis=1))
    axes[2].set(xlabel="time (s)", ylabel="‖u_h‖ (N·m)", title="Human effort")
    names = list(runs)
    med = [float(np.median(runs[n].extras["update_seconds"])) * 1e3 for n in names]
    axes[3].bar([labels.strategy(n) for n in names], med,
                color=[labels.color(n) for n in names])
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


def figure_observation_model(runs, summary: pd.DataFrame, stove=None):
    """Fig. 4 (Section 6.2): the kitchen task from above with each condition's hand path, the
    cost so far (Eq. 2 up to each time) and the total cost per condition (``summary``, from
    ``simulations.summarise_observation_model``) as a percentage of Share's; with the person
    sensitivity table in ``summary.attrs``, a fourth panel: each person's costs as a
    percentage of Share's."""
    sensitivity = summary.attrs.get("sensitivity")
    panels = 3 if sensitivity is None else 4
    fig, axes = plt.subplots(1, panels, figsize=(11 + 4 * (panels - 3), 3.4))
    r0 = next(iter(runs.values()))
    arm = _arm()
    ax = axes[0]
    t = r0.samples["t"]
    ax.plot(*arm.fk(r0.samples["xi_star"][:, :2]).T, color="black", lw=2, label="correct")
    initial = r0.strategy.family.sample(r0.strategy.theta0, t[::10])[:, :2]
    ax.plot(*arm.fk(initial).T, color="black", ls=":", lw=1, label="initial")
    for c, r in runs.items():
        ax.plot(*arm.fk(r.samples["q"]).T, color=labels.CONDITION_COLORS[c], lw=1.2,
                label=labels.CONDITION[c])
    if stove is not None:
        ax.add_patch(plt.Circle(stove, STOVE_RADIUS, color="#d62728", alpha=0.3))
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
        axes[1].plot(s["t"], cumulative_cost(s, Q_ARM, R_ARM), color=labels.CONDITION_COLORS[c],
                     label=labels.CONDITION[c])
    axes[1].set(xlabel="time (s)", ylabel="cost so far", title="Cost J(θ*) over the task")
    axes[1].legend(fontsize=7, frameon=False)
    names = summary.index.tolist()
    costs = summary["total_cost"].tolist()
    axes[2].bar([labels.CONDITION[c] for c in names], costs,
                color=[labels.CONDITION_COLORS[c] for c in names])
    for i, v in enumerate(costs):
        axes[2].text(i, v, f"{100 * v / costs[0]:.0f} %", ha="center", va="bottom", fontsize=7)
    axes[2].set(ylabel="total cost", title="Total cost (Eq. 2)")
    axes[2].tick_params(axis="x", labelsize=7)
    if sensitivity is not None:
        _sensitivity_panel(axes[3], sensitivity)
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.22 if sensitivity is not None else 0.15,
                        top=0.88, wspace=0.35)
    return fig


def _sensitivity_panel(ax, sensitivity: pd.DataFrame):
    """LQR+L's total cost as a percentage of Share's, per simulated person (grouped bars)."""
    person = ["kp", "kv", "engage", "release"]
    groups = list(sensitivity.groupby(person, sort=False))
    for j, c in enumerate(("lqrl_ideal", "lqrl_actual")):
        pct = [100 * float(g.loc[g["condition"] == c, "total_cost"].iloc[0])
               / float(g.loc[g["condition"] == "share", "total_cost"].iloc[0]) for _, g in groups]
        ax.bar(np.arange(len(groups)) + 0.4 * (j - 0.5), pct, width=0.4,
               color=labels.CONDITION_COLORS[c], label=labels.CONDITION[c])
    ax.axhline(100, color=labels.CONDITION_COLORS["share"], lw=1, ls="--", label="Share")
    ax.set_xticks(np.arange(len(groups)),
                  [f"k_p {kp:g}\nk_v {kv:g}\n{engage:g}/{release:g}"
                   for (kp, kv, engage, release), _ in groups], fontsize=6)
    ax.set_yscale("log")
    ax.set(ylabel="% of Share's total cost", title="Sensitivity to the person")
    ax.legend(fontsize=7, frameon=False)


def figure_hypothesis_space(summary: pd.DataFrame):
    """Fig. 5 (Section 6.3): total cost and corrections against the hidden feature's weight,
    per condition (``summary``, from ``simulations.summarise_hypothesis_space``)."""
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    for c in labels.CONDITION:
        runs = summary[summary["condition"] == c]
        if runs.empty:
            continue
        for ax, key in zip(axes, ("total_cost", "corrections"), strict=True):
            ax.plot(runs["hidden_weight"], runs[key], "o-", color=labels.CONDITION_COLORS[c],
                    label=labels.CONDITION[c], ms=3)
    axes[0].set(xlabel="hidden feature weight w_u (rad)", ylabel="total cost",
                title="Total cost")
    axes[1].set(xlabel="hidden feature weight w_u (rad)", ylabel="corrections",
                title="Number of corrections")
    axes[0].legend(fontsize=7, frameon=False)
    fig.subplots_adjust(left=0.08, right=0.99, bottom=0.16, top=0.88, wspace=0.3)
    return fig


def _arm():
    return PlanarArm()
