"""The simulated persons' compiled kernels: ``realistic_torque``, one tick of
``person.models.RealisticParticipant``'s push, and the layouts of its packed arguments;
``spring_torque``, the browser drag's hand on a spring (``VirtualSpringParticipant``).

Registered (``REFERENCES``) against its equation of record, ``person.models.realistic_push``
(plain NumPy), and tests/hardware/test_hw_compiled.py runs both on random inputs and asserts
they agree. The compiled controller tick (``hardware.control.compiled_tick``) calls it inside
the tick; ``RealisticParticipant.torque`` calls it once a tick in Python.
"""

from __future__ import annotations

import enum
import math

import numpy as np
from numba import njit, types

from lqrl.layouts import flat_layout, indices

# ``realistic_torque``'s packed arguments, each named where it is built: the scalar traits
# (``PERSON``), the per-joint rows of the gains and of the lag, the columns of a seen row, the
# ring and holding counters (int64) and the clock of the last decision (float64)
PERSON = np.dtype([("delay", "f8"), ("release", "f8"), ("engage", "f8"), ("hold", "f8"),
                   ("pause", "f8"), ("lag", "f8"), ("gain", "f8"), ("noise", "f8"),
                   ("noise_rel", "f8"), ("predict", "f8")])
GAIN_ROWS = ("kp", "kv", "strength")
LAG_ROWS = ("u", "noise")
SEEN_COLUMNS = ("t", "dist")
COUNTERS = ("head", "count", "holding", "draw")
CLOCKS = ("since",)
#: the same, as the indices (offsets) the kernel and ``person.models.realistic_push`` use
TRAIT, GAIN, LAG = flat_layout(PERSON), indices("GainRows", GAIN_ROWS), indices("LagRows", LAG_ROWS)
SEEN, COUNTER = indices("SeenColumns", SEEN_COLUMNS), indices("Counters", COUNTERS)
CLOCK = indices("Clocks", CLOCKS)


class Need(enum.IntEnum):
    """What ``realistic_torque`` returns: done, or what it needs before it can run."""

    DONE = 0
    DRAWS = 1  # the standard normals are used up: refill and call again
    ROOM = 2  # the ring of what the person saw is full: grow it and call again


_V, _M2 = types.float64[:], types.float64[:, ::1]


@njit(types.int64(types.float64, _V, _V, _M2, types.int64[::1], types.float64[::1], _V, _M2,
                  _M2, _M2, types.float64[::1]), cache=True, boundscheck=True)
def realistic_torque(t, x, xi_star, seen, state, clock, p, gains, lag, draws, out):
    """One tick of ``RealisticParticipant`` into ``out`` (``person.models.realistic_push``).

    seen: a ring of what the person saw, one row per tick (``SEEN_COLUMNS``: time, the error
    they expect, ‖e_p + predict·e_v‖ with e = ξ* − x),
    its head and count in ``state`` (``COUNTERS``); clock: when they last took hold or let go
    (``CLOCKS``). p: the traits (``PERSON``). gains: rows ``GAIN_ROWS``. lag: rows ``LAG_ROWS``
    (the lagged push and noise). draws: standard normals, one row per holding tick
    (``state[draw]`` is the next). Returns ``Need.DONE``; or, having changed nothing,
    ``Need.ROOM`` or ``Need.DRAWS`` (the caller grows or refills and calls again).
    """
    n = gains.shape[1]
    cap = seen.shape[0]
    head, count = state[COUNTER.head], state[COUNTER.count]
    if count == cap:
        return Need.ROOM
    if state[COUNTER.draw] >= draws.shape[0]:
        return Need.DRAWS
    k = (head + count) % cap
    ahead = p[TRAIT.predict]
    dist_now = 0.0
    for j in range(n):  # the error they expect ``predict`` s ahead, e_p + predict·e_v, kept in
        d = xi_star[j] - x[j] + ahead * (xi_star[n + j] - x[n + j])  # ``out`` for the push
        out[j] = d
        dist_now += d * d
    seen[k, SEEN.t] = t
    seen[k, SEEN.dist] = math.sqrt(dist_now)
    count += 1
    # what they saw ``delay`` ago: the newest observation at least that old
    then = t - p[TRAIT.delay] + 1e-9
    while count > 1 and seen[(head + 1) % cap, SEEN.t] <= then:
        head, count = (head + 1) % cap, count - 1
    state[COUNTER.head], state[COUNTER.count] = head, count
    if seen[head, SEEN.t] <= then:
        held = t - clock[CLOCK.since]
        if state[COUNTER.holding]:
            if seen[head, SEEN.dist] < p[TRAIT.release] or held >= p[TRAIT.hold]:
                state[COUNTER.holding] = 0
                clock[CLOCK.since] = t
        elif seen[head, SEEN.dist] > p[TRAIT.engage] and held >= p[TRAIT.pause]:
            state[COUNTER.holding] = 1
            clock[CLOCK.since] = t
    u, noise = lag[LAG.u], lag[LAG.noise]
    if state[COUNTER.holding] == 0:  # the hand is off the handle: no torque at all
        for j in range(n):
            u[j] = 0.0
            noise[j] = 0.0
            out[j] = 0.0
        return Need.DONE
    a = p[TRAIT.lag]
    w = draws[state[COUNTER.draw]]
    state[COUNTER.draw] += 1
    gain, noise0, noise_rel = p[TRAIT.gain], p[TRAIT.noise], p[TRAIT.noise_rel]
    for j in range(n):
        kv, strength = gains[GAIN.kv, j], gains[GAIN.strength, j]
        f = gains[GAIN.kp, j] * out[j] + kv * xi_star[n + j]  # out[j]: the expected error
        f = strength if f > strength else (-strength if f < -strength else f)
        u[j] = u[j] + a * (f - u[j])
        sigma = noise0 + noise_rel * abs(u[j])
        noise[j] = noise[j] + a * (w[j] * sigma * gain - noise[j])
        out[j] = u[j] - kv * x[n + j] + noise[j]  # push, the hand's viscosity, noise
    return Need.DONE


#: kernel name → the equations of record it computes ("module:function")
#: the rows of ``spring_torque``'s packed argument: the handle (NaN: a joint not held), and
#: per joint the spring's stiffness and damping and the most the hand pushes
SPRING_ROWS = ("handle", "k", "b", "max_torque")
SPRING = indices("SpringRows", SPRING_ROWS)


@njit(types.void(_M2, _V, types.float64[::1]), cache=True, boundscheck=True)
def spring_torque(spring, x, out):
    """``person.models.spring_push`` of the rows ``SPRING_ROWS`` at x = [q; q̇] into ``out``:
    clip(k (q_handle − q) − b q̇, ±max_torque) on a held joint, 0 on the others."""
    n = out.shape[0]
    for j in range(n):
        h = spring[SPRING.handle, j]
        if h != h:
            out[j] = 0.0
            continue
        u = spring[SPRING.k, j] * (h - x[j]) - spring[SPRING.b, j] * x[n + j]
        top = spring[SPRING.max_torque, j]
        out[j] = -top if u < -top else (top if u > top else u)


REFERENCES: dict[str, tuple[str, ...]] = {"realistic_torque": ("person.models:realistic_push",),
                                          "spring_torque": ("person.models:spring_push",)}
