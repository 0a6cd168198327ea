"""A protocol that passes the reader can run: what the loop, the plan, the participant display and
the figures need is checked when it is read (issues 27 and 29.2), each refusal one line naming
the file and the key."""

import copy

import numpy as np
import pytest

from lqrl.errors import InputError
from lqrl.strategies.share import Share, share_tick
from lqrl.trajectories import WristFamily
from study.protocol import load_protocol, parse_protocol

GOOD = load_protocol().to_dict()


@pytest.mark.parametrize("edit, key, what", [
    # 29.2: accepted by serve, then every trial start refused (or a hang, or a crash)
    (lambda r: r["study"].update(dt=0.5), "study.dt", "loop's period, 0.001 s"),
    (lambda r: r["strategies"]["deform"].update(window=0), "strategies.deform.window", "> 0"),
    (lambda r: r["strategies"]["deform"].update(window=1e6), "strategies.deform.window",
     "at most 10 s"),
    (lambda r: r["study"].update(practice_trials=10**9), "study.practice_trials", "at most 10"),
    (lambda r: r["questionnaire"][0].update(scale=[1, 10**7]), "questionnaire[0].scale",
     "at most 11 points"),
    (lambda r: r["tasks"]["global"].update(theta0=[1e300] * 7), "tasks.global.theta0",
     "within ±100"),
    # 27: Share's ramp divides (ZeroDivisionError), a trial too long to hold in memory
    (lambda r: r["strategies"]["share"].update(ramp=0), "strategies.share.ramp", "> 0"),
    (lambda r: r["study"].update(duration=1e9), "study.duration", "GiB in memory"),
    (lambda r: r["strategies"]["lqrl"].update(sparse=8), "strategies.lqrl.sparse",
     "at most the 7 parameters"),
    # strings a page or a figure shows: plain text, one line, not endless
    (lambda r: r["questionnaire"][0].update(
        text="<iframe srcdoc=\"<script>parent.document.body.dataset.x='1'</script>\">"),
     "questionnaire[0].text", "not HTML markup"),
    (lambda r: r["questionnaire"][0].update(text="two\nlines"), "questionnaire[0].text",
     "plain text on one line"),
    (lambda r: r["questionnaire"][0].update(text="x" * 501), "questionnaire[0].text",
     "at most 500 characters"),
    (lambda r: r["questionnaire"][0].update(anchors=["<b>no</b>", "yes"]),
     "questionnaire[0].anchors", "not HTML markup"),
    (lambda r: r["study"].update(name="a\x00b"), "study.name", "plain text"),
    (lambda r: r["tasks"].update(all=r["tasks"]["global"]), "tasks.all", "not 'all'"),
    (lambda r: r["tasks"].update({f"t{i}": r["tasks"]["global"] for i in range(12)}), "tasks",
     "at most 12 tasks"),
    (lambda r: r["questionnaire"].extend(
        [dict(r["questionnaire"][0], id=f"q{i}") for i in range(50)]), "questionnaire",
     "at most 50 items"),
])
def test_what_cannot_run_is_refused_when_read(edit, key, what):
    raw = copy.deepcopy(GOOD)
    edit(raw)
    with pytest.raises(InputError) as err:
        parse_protocol(raw, "my.toml")
    msg = str(err.value)
    assert msg.startswith(f"my.toml: {key}") and what in msg
    assert "\n" not in msg and len(msg) < 400


def test_text_with_dollars_and_comparisons_is_plain_text_and_kept():
    raw = copy.deepcopy(GOOD)
    raw["questionnaire"][0]["text"] = "It cost me $5 of effort, i.e. < 10 % of my strength."
    raw["tasks"]["$x"] = raw["tasks"].pop("local")
    p = parse_protocol(raw, "my.toml")
    assert p.questionnaire[0].text.startswith("It cost me $5") and "$x" in p.tasks


def test_share_with_no_ramp_returns_to_full_gains_at_once_and_refuses_nan():
    """ramp = 0 (Section 6.2's Share) never divides by it: zero gains while held and for the
    quiet time, full gains right after (the Python kernel; the compiled one is checked equal
    in tests/lqrl)."""
    gain = np.zeros((3, 6))
    share = Share(WristFamily(), np.zeros(7), gain, quiet=0.5, ramp=0.0)
    s = share._share[0]
    s["last"] = 1.0
    for t, scale in [(1.2, 0.0), (1.5, 1.0), (2.0, 1.0)]:
        assert share_tick(gain, np.zeros(6), np.zeros(6), np.zeros(3), t, share._share,
                          np.zeros(3))
        assert s["scale"] == scale
    with pytest.raises(InputError, match="finite and >= 0"):
        Share(WristFamily(), np.zeros(7), gain, quiet=float("nan"))
