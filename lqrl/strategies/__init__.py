"""Interaction strategies behind one interface (``Strategy.step``): LQR+L and its baselines."""

from __future__ import annotations

from lqrl.errors import InputError
from lqrl.strategies.base import Strategy
from lqrl.strategies.deform import Deform
from lqrl.strategies.impedance import Impedance
from lqrl.strategies.lqr_learning import LQRLearning
from lqrl.strategies.replan import Replan
from lqrl.strategies.share import Share

STRATEGIES: dict[str, type[Strategy]] = {
    cls.name: cls for cls in (LQRLearning, Share, Deform, Impedance, Replan)
}


def make_strategy(name: str, family, theta0, gain, **options) -> Strategy:
    """Build a strategy by its name ("lqrl", "share", "deform", "replan", "impedance")."""
    try:
        cls = STRATEGIES[name]
    except KeyError:
        raise InputError(
            f"unknown strategy {name!r}; choose one of: {', '.join(sorted(STRATEGIES))}"
        ) from None
    return cls(family, theta0, gain, **options)


__all__ = [
    "STRATEGIES", "Deform", "Impedance", "LQRLearning", "Replan", "Share", "Strategy",
    "make_strategy",
]
