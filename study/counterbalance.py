"""Counterbalancing (Section 7.4): strategy order and task order, each by a balanced Latin square.

Williams designs: the first row is 1, 2, n, 3, n−1, 4, …; each next row adds 1 (mod n); for odd n
every row is also used reversed (2n rows), so that every condition follows every other equally
often. Participant number p (1, 2, …) picks the rows, so the plan is deterministic, printable
before the session and the same after a restart.

Strategy and task orders are counterbalanced *separately*: the task row advances by one extra
step after each full pass over the strategy rows, so the two orders are not always paired alike.
"""

from __future__ import annotations

from dataclasses import dataclass

from lqrl.errors import InputError


def williams(n: int) -> list[list[int]]:
    """Rows of the balanced Latin square for n conditions (0-based condition indices)."""
    if n < 1:
        raise InputError("williams: need at least one condition")
    first = [0]
    lo, hi = 1, n - 1
    take_lo = True
    while len(first) < n:
        if take_lo:
            first.append(lo)
            lo += 1
        else:
            first.append(hi)
            hi -= 1
        take_lo = not take_lo
    rows = [[(c + r) % n for c in first] for r in range(n)]
    if n % 2 == 1 and n > 1:
        rows += [list(reversed(row)) for row in rows]
    return rows


def order_for(items: list[str], participant: int, shift: int = 0) -> list[str]:
    """The order of ``items`` for participant number ``participant`` (>= 1)."""
    if participant < 1:
        raise InputError(f"participant number must be >= 1, got {participant}")
    rows = williams(len(items))
    row = rows[(participant - 1 + shift) % len(rows)]
    return [items[i] for i in row]


def orders(strategies: list[str], tasks: list[str], participant: int):
    """(strategy order, task order) for a participant, counterbalanced separately."""
    n_strategy_rows = len(williams(len(strategies)))
    shift = (participant - 1) // n_strategy_rows
    return order_for(strategies, participant), order_for(tasks, participant, shift)


@dataclass(frozen=True)
class Step:
    """One step of a session: a trial, the questionnaire after a strategy block, or a break."""

    index: int
    kind: str  # "trial" | "questionnaire" | "break"
    block: int  # 0-based strategy block
    strategy: str
    task: str = ""
    trial_kind: str = ""  # "practice" | "recorded" for trials

    def describe(self) -> str:
        if self.kind == "trial":
            return f"{self.trial_kind:<9} {self.strategy:<7} {self.task}"
        if self.kind == "questionnaire":
            return f"questionnaire about {self.strategy}"
        return "break"


def make_plan(protocol, participant: int) -> list[Step]:
    """The whole session of one participant.

    Each strategy block: the protocol's unrecorded tasks (e.g. training) once, then for each task
    in the participant's task order ``practice_trials`` familiarisation trials and the recorded
    trial; the questionnaire after the block; a break between blocks.
    """
    strategy_order, task_order = orders(protocol.strategies, protocol.recorded_tasks, participant)
    steps: list[Step] = []

    def add(kind, block, strategy, task="", trial_kind=""):
        steps.append(Step(len(steps), kind, block, strategy, task, trial_kind))

    for b, strategy in enumerate(strategy_order):
        if b > 0:
            add("break", b, strategy)
        for task in protocol.practice_tasks:
            add("trial", b, strategy, task, "practice")
        for task in task_order:
            for _ in range(protocol.practice_trials):
                add("trial", b, strategy, task, "practice")
            add("trial", b, strategy, task, "recorded")
        if protocol.questionnaire:
            add("questionnaire", b, strategy)
    return steps


def format_plan(protocol, participant: int, code: str = "") -> str:
    """The plan as text, to print before the session."""
    strategy_order, task_order = orders(protocol.strategies, protocol.recorded_tasks, participant)
    who = f"participant {participant}" + (f" ({code})" if code else "")
    lines = [
        f"plan for {who}, protocol {protocol.name!r}",
        f"strategy order: {', '.join(strategy_order)}   task order: {', '.join(task_order)}",
    ]
    lines += [f"{s.index + 1:>3}. {s.describe()}" for s in make_plan(protocol, participant)]
    return "\n".join(lines)
