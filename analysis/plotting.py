"""matplotlib as every figure of lqrl-study is drawn: the Agg backend (no display needed), the
house style, and ``render`` (a figure as PNG and SVG bytes, with reproducible metadata).

Its own module so that a command drawing only Section 6's or the power analysis's figures does
not load the study statistics (pingouin) that ``analysis.figures`` needs.
"""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

#: text.parse_math off: every label is drawn as the text it is — task names, questionnaire
#: items and strategy names are a lab's own text, and a "$" in one would otherwise start
#: matplotlib's mathtext (a parse error, or the name drawn as math)
plt.rcParams.update({"svg.fonttype": "none", "font.size": 9, "axes.spines.top": False,
                     "axes.spines.right": False, "svg.hashsalt": "lqrl-study",
                     "text.parse_math": False})


def render(fig: Figure) -> dict[str, bytes]:
    """The figure as PNG and SVG bytes."""
    out = {}
    for fmt, kw in (("png", {"dpi": 150}), ("svg", {})):
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, metadata=_metadata(fmt), **kw)
        out[fmt] = buf.getvalue()
    plt.close(fig)
    return out


def _metadata(fmt: str) -> dict:
    return {"Date": None} if fmt == "svg" else {"Software": "lqrl-study (matplotlib)"}
