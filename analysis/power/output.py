"""The power analysis's outputs: power.json, power.csv, the power curves (PNG, SVG) and
power.html (the report section), all built in memory and each written whole."""

from __future__ import annotations

import html
from pathlib import Path

import pandas as pd

from analysis import labels, plotting
from analysis.report import dumps, inline_svg
from study.output_files import OutputFolder

OUTPUTS = ("power.json", "power.csv", "power.png", "power.svg", "power.html")


def rows(res: dict) -> list[dict]:
    """One row per measure × test × N: the tidy table of power.csv."""
    out = []
    ns = res["participants"]
    for m, r in res["measures"].items():
        tests = [("anova", e, "", "", "", r["anova"][e], r["anova_mcse"][e],
                  r["smallest_n"]["anova"][e]) for e in r["anova"]]
        tests += [("simple_effect", "strategy", t, "", "", r["simple_effects"][t],
                   r["simple_effects_mcse"][t], r["smallest_n"]["simple_effects"][t])
                  for t in r["simple_effects"]]
        tests += [("posthoc", "paired t (Holm)", p["task"], p["A"], p["B"], p["power"],
                   p["mcse"], p["smallest_n"]) for p in r["posthoc"]]
        for family, effect, task, a, b, power, mcse, smallest in tests:
            for n, pw, se in zip(ns, power, mcse, strict=True):
                out.append({"measure": m, "family": family, "effect": effect, "task": task,
                            "A": a, "B": b, "n": n, "power": pw, "mcse": se,
                            "smallest_n": smallest})
    return out


def label(row: dict) -> str:
    """A person's name for one test of ``rows``."""
    if row["family"] == "anova":
        return "ANOVA " + row["effect"].replace(":", " × ")
    if row["family"] == "simple_effect":
        return f"strategy within {row['task']}"
    where = "all tasks" if row["task"] == "all" else row["task"]
    return f"{labels.strategy(row['A'])} vs {labels.strategy(row['B'])} ({where})"


def curves(res: dict):
    """The power-curve figure: one row of panels per measure (ANOVA effects, simple effects,
    pairwise tests within the tasks, pairwise tests over all tasks), power against N, one line
    per test (pairwise: colour = pair, line style = task), the target dashed."""
    import matplotlib.pyplot as plt

    table = pd.DataFrame(rows(res))
    table["pair"] = table["A"] + "/" + table["B"]
    measures = list(res["measures"])
    panels = [("ANOVA", table["family"] == "anova"),
              ("Simple effects of strategy", table["family"] == "simple_effect"),
              ("Pairwise within tasks (Holm)",
               (table["family"] == "posthoc") & (table["task"] != "all")),
              ("Pairwise over all tasks (Holm)",
               (table["family"] == "posthoc") & (table["task"] == "all"))]
    pairs = list(dict.fromkeys(table.loc[table["family"] == "posthoc", "pair"]))
    styles = dict(zip(res["tasks"], ["-", "--", ":", "-."] * len(res["tasks"]), strict=False))
    height = 3.9 * len(measures)
    fig, axes = plt.subplots(len(measures), len(panels), figsize=(13, height), squeeze=False)
    fig.subplots_adjust(left=0.05, right=0.99, bottom=1.45 / height, top=1 - 0.5 / height,
                        wspace=0.22, hspace=1.45 / 3.9)
    for i, m in enumerate(measures):
        for j, (title, mask) in enumerate(panels):
            ax = axes[i, j]
            sub = table[mask & (table["measure"] == m)]
            for _, g in sub.groupby(["effect", "task", "A", "B"], sort=False):
                first = g.iloc[0].to_dict()
                style = {}
                if first["family"] == "posthoc":
                    style = {"color": f"C{pairs.index(first['pair'])}",
                             "ls": styles.get(first["task"], "-")}
                ax.plot(g["n"], g["power"], marker="o", ms=3, lw=1, label=label(first),
                        **style)
            ax.axhline(res["target"], color="black", lw=0.8, ls=(0, (4, 3)))
            ax.set_ylim(-0.02, 1.02)
            ax.set_xticks(res["participants"])
            ax.set_xlabel("participants N")
            ax.set_title(f"{labels.MEASURE.get(m, m)}: {title}", fontsize=8.5)
            if j == 0:
                ax.set_ylabel("power")
            ax.legend(fontsize=6, frameon=False, loc="upper center", ncol=2 if j == 2 else 1,
                      bbox_to_anchor=(0.5, -0.2))
    fig.suptitle(f"Power by N: {res['sims']} simulated datasets per N, α = {res['alpha']:g}, "
                 f"target {res['target']:g} (dashed); {res['source'].get('model', '')}",
                 fontsize=9, y=1 - 0.12 / height, va="top")
    return fig


def _summary_table(res: dict, measure: str) -> pd.DataFrame:
    table = pd.DataFrame(rows(res))
    sub = table[table["measure"] == measure]
    out = []
    for _, g in sub.groupby(["family", "effect", "task", "A", "B"], sort=False):
        first = g.iloc[0].to_dict()
        row = {"test": label(first)}
        for n, pw, se in zip(g["n"], g["power"], g["mcse"], strict=True):
            row[f"N = {n}"] = f"{pw:.3f} ± {se:.3f}"
        smallest = first["smallest_n"]
        row[f"smallest N ≥ {res['target']:g}"] = "–" if pd.isna(smallest) else int(smallest)
        out.append(row)
    return pd.DataFrame(out)


def section_html(res: dict, svg: bytes) -> str:
    """The report section: what was assumed, the curves, one table per measure."""
    src = res["source"]
    eng = res["engine"]
    parts = ["<section id='power'><h2>Power analysis</h2>",
             f"<p>Source: {html.escape(str(src.get('kind')))} — "
             f"{html.escape(str(src.get('model', '')))}. {res['sims']} simulated datasets per "
             f"N; α = {res['alpha']:g}; sphericity correction: {html.escape(res['correction'])}"
             f"; seed {res['seed']}. Engine: {html.escape(str(eng['scheduler']))} "
             f"({eng['workers']} worker(s)).</p>",
             "<p class='note'>Power is the fraction of simulated datasets in which "
             "<code>lqrl-study analyze</code> would report the test significant, by its own "
             "rule: simple effects and the per-task pairwise tests count only when the "
             "strategy × task interaction is significant; the pairwise tests over all tasks "
             "only when it is not. ± is the Monte Carlo standard error.</p>",
             "<figure>" + inline_svg(svg) + "</figure>"]
    for m in res["measures"]:
        parts.append(f"<h3>{html.escape(labels.MEASURE.get(m, m))}</h3>")
        parts.append(_summary_table(res, m).to_html(index=False, border=0, escape=True))
    parts.append("</section>")
    return "\n".join(parts)


def build(res: dict) -> dict[str, bytes]:
    """Every output file's bytes (nothing is written)."""
    rendered = plotting.render(curves(res))
    page = ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
            "<title>lqrl-study power analysis</title><style>body{font-family:system-ui,"
            "sans-serif;max-width:1180px;margin:2em auto;padding:0 1em}table{border-collapse:"
            "collapse;font-size:.85em}th,td{border-bottom:1px solid #ddd;padding:.2em .5em}"
            ".note{color:#555}figure svg{width:100%;height:auto}</style></head><body>"
            + section_html(res, rendered["svg"]) + "</body></html>")
    return {"power.json": (dumps(res) + "\n").encode(),
            "power.csv": pd.DataFrame(rows(res)).to_csv(index=False).encode(),
            "power.png": rendered["png"], "power.svg": rendered["svg"],
            "power.html": page.encode()}


def output_folder(out_dir: str | Path, force: bool = False) -> OutputFolder:
    """The outputs' folder, checked before any work (``study.output_files``)."""
    folder = OutputFolder(out_dir, what="the power analysis", force=force)
    folder.check(OUTPUTS)
    return folder


def write(res: dict, out_dir: str | Path, force: bool = False) -> dict[str, Path]:
    """Write the outputs into ``out_dir`` (each whole); InputError when it cannot be written or
    an output's name is taken by a file an earlier run did not write (``force``: replace it)."""
    return output_folder(out_dir, force).write(build(res))
