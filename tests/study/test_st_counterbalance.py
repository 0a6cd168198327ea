"""Williams squares: deterministic plans, each order equally often over 12 participants."""

from collections import Counter

import pytest

from lqrl.errors import InputError
from study.counterbalance import format_plan, make_plan, orders, williams
from study.protocol import load_protocol


def test_williams_matches_the_textbook_squares():
    # docs/design.md §4: for 3, 123 231 312 321 132 213 (0-based here)
    assert williams(3) == [[0, 1, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0], [0, 2, 1], [1, 0, 2]]
    assert williams(4)[0] == [0, 1, 3, 2]


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_every_condition_follows_every_other_equally_often(n):
    rows = williams(n)
    follows = Counter((r[i], r[i + 1]) for r in rows for i in range(n - 1))
    assert len(follows) == n * (n - 1) and len(set(follows.values())) == 1
    for col in range(n):  # and each condition sits in each position equally often
        assert len(set(Counter(r[col] for r in rows).values())) == 1


def test_twelve_participants_see_each_order_of_each_factor_equally_often():
    p = load_protocol()
    s_orders, t_orders, pairs = Counter(), Counter(), Counter()
    for k in range(1, 13):
        s, t = orders(p.strategies, p.recorded_tasks, k)
        s_orders[tuple(s)] += 1
        t_orders[tuple(t)] += 1
        pairs[(tuple(s), tuple(t))] += 1
    assert len(s_orders) == 6 and set(s_orders.values()) == {2}
    assert len(t_orders) == 6 and set(t_orders.values()) == {2}
    assert len(pairs) == 12  # separately counterbalanced: no pairing repeats


def test_the_plan_is_deterministic_and_has_practice_before_each_recorded_trial():
    p = load_protocol()
    plan = make_plan(p, 5)
    assert plan == make_plan(p, 5)
    assert format_plan(p, 5, "P05") == format_plan(p, 5, "P05")
    trials = [s for s in plan if s.kind == "trial"]
    recorded = [s for s in trials if s.trial_kind == "recorded"]
    assert len(recorded) == 9 and len({(s.strategy, s.task) for s in recorded}) == 9
    for s in recorded:
        before = plan[s.index - 1]
        assert (before.trial_kind, before.strategy, before.task) == ("practice", s.strategy, s.task)
    kinds = [s.kind for s in plan]
    assert kinds.count("questionnaire") == 3 and kinds.count("break") == 2
    assert plan[-1].kind == "questionnaire"
    assert "strategy order" in format_plan(p, 5)


def test_participant_numbers_start_at_one():
    with pytest.raises(InputError, match=">= 1"):
        orders(["a", "b"], ["c"], 0)
