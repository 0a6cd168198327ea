"""The supervisor's per-tick checks as equations of record (plain NumPy), with the codes they
return; ``hardware.safety.supervisor`` runs their compiled twins (``hardware._compiled``, tested
equal) and
turns a code into its one-line cause.

- ``reading_fault``: q or q̇ not finite; tau_h not finite; a joint that moved further since the
  previous reading than the velocity limit allows; a joint beyond its soft limits; a joint
  faster than the velocity limit.
- ``clamp``: a torque that is not finite, or clamped per joint to ±``tau_max``.
- ``follow_limits``: the soft limits of a joint re-enabled beyond them, following it inwards.

A paced supervisor's clock checks (a stalled tick, a lost heartbeat) have their codes here too:
they compare two times, which the supervisor and the compiled tick do inline.
"""

from __future__ import annotations

import enum

import numpy as np


class Problem(enum.IntEnum):
    """What a check found (NONE: nothing)."""

    NONE = 0
    Q_NOT_FINITE = 1
    QD_NOT_FINITE = 2
    TAU_H_NOT_FINITE = 3
    JUMP = 4
    SOFT_LIMIT = 5
    TOO_FAST = 6
    TORQUE_NOT_FINITE = 7
    CLAMPED = 8
    STALLED = 9  # no tick for longer than the stall limit (a paced loop's clock)
    HEARTBEAT_LOST = 10  # the app's heartbeat missing for longer than its timeout


def reading_fault(q, qd, tau_h, prev_q, elapsed, jump_rate, jump_floor, lo, hi,
                  qd_max) -> tuple[Problem, int]:
    """(the first problem of a reading, its joint or −1), in this order: q, then q̇ not finite;
    tau_h not finite; a joint that moved further since the previous reading than
    ``jump_rate``·elapsed + ``jump_floor`` allows (the worst one); the first joint outside its
    soft limits [lo, hi]; the first faster than ``qd_max``. ``tau_h`` and ``prev_q`` are empty
    when the robot measures no human torque or there is no previous reading to compare with."""
    if not np.all(np.isfinite(q)):
        return Problem.Q_NOT_FINITE, -1
    if not np.all(np.isfinite(qd)):
        return Problem.QD_NOT_FINITE, -1
    if not np.all(np.isfinite(tau_h)):
        return Problem.TAU_H_NOT_FINITE, -1
    if len(prev_q):
        step = np.abs(q - prev_q)
        allowed = jump_rate * elapsed + jump_floor
        if np.any(step > allowed):
            return Problem.JUMP, int(np.argmax(step - allowed))
    out = (q < lo) | (q > hi)
    if out.any():
        return Problem.SOFT_LIMIT, int(np.argmax(out))
    fast = np.abs(qd) > qd_max
    if fast.any():
        return Problem.TOO_FAST, int(np.argmax(fast))
    return Problem.NONE, -1


def clamp(tau, tau_max) -> tuple[Problem, np.ndarray]:
    """(problem, torque): TORQUE_NOT_FINITE, CLAMPED with the clamped torque, or NONE."""
    if not np.all(np.isfinite(tau)):
        return Problem.TORQUE_NOT_FINITE, tau
    if np.any(np.abs(tau) > tau_max):
        return Problem.CLAMPED, np.clip(tau, -tau_max, tau_max)
    return Problem.NONE, tau


def follow_limits(lo, hi, q_lo, q_hi, q, tol) -> tuple[np.ndarray, np.ndarray, bool]:
    """(lo, hi, still recovering): the soft limits in force ``lo``/``hi`` of a robot re-enabled
    with a joint beyond its normal ones ``q_lo``/``q_hi`` follow the joint at q inwards (within
    ``tol``), never outwards, and never inside the normal limits."""
    lo = np.minimum(q_lo, np.maximum(lo, q - tol))
    hi = np.maximum(q_hi, np.minimum(hi, q + tol))
    return lo, hi, bool(np.any(lo < q_lo) or np.any(hi > q_hi))
