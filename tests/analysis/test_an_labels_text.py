"""Labels are a lab's own text (task names, questionnaire items): analyze's and power's figures
draw them as text, so a "$" (e.g. "$x", "$5") is neither a mathtext parse error nor math
(issue 27)."""

import matplotlib.pyplot as plt

from analysis import plotting


def test_a_dollar_in_a_label_is_drawn_as_text():
    fig, ax = plt.subplots()
    ax.bar(["$x", "a $5 task"], [1.0, 2.0])
    ax.set_title("Task $\\foo$")  # mathtext: a parse error (ValueError)
    ax.legend(["It cost me $5 of $effort"])  # mathtext: drawn as math, the $ gone
    rendered = plotting.render(fig)
    svg = rendered["svg"].decode()
    assert "Task $\\foo$" in svg and "It cost me $5 of $effort" in svg
    assert rendered["png"].startswith(b"\x89PNG")
