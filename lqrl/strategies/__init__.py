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
    """Build a strategy by its name.

    Parameters
    ----------
    name : {"lqrl", "share", "deform", "replan", "impedance"}
        LQR+L (Eq. 9 + Eq. 12), the baselines Share, Deform and Replan, or plain impedance.
    family : Trajectory
        The trajectory family ξ(θ, t) the strategy tracks (and LQR+L learns).
    theta0 : array_like, shape (m,)
        The initial parameters θ0.
    gain : ndarray, shape (n, 2n)
        The LQR gain K (``lqrl.lqr.lqr``).
    **options
        The strategy's own options (e.g. LQR+L's ``rule``, Share's threshold).

    Returns
    -------
    Strategy
        A strategy reset to θ0 at t = 0.

    Raises
    ------
    InputError
        An unknown name, or θ0 or the gain of the wrong size.
    """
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
