"""Simulated participants: models of how a person pushes the robot.

Each returns the human torque u_h from what the person sees: the robot's state x, the robot's
desired state ξ(θ) and the correct state ξ(θ*).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from lqrl.errors import InputError
from lqrl.layouts import named
from person.kernel import (
    CLOCK,
    COUNTER,
    GAIN,
    GAIN_ROWS,
    LAG,
    PERSON,
    SEEN,
    SPRING,
    TRAIT,
    Need,
    realistic_torque,
)
from person.population import Traits, population


class Participant(ABC):
    """A simulated person. ``reset(seed)`` starts a trial; ``torque`` is called every tick.

    ``follows_handle``: True for a person who follows the browser's drag handle (the virtual
    spring): the loop then hands them every move of it with ``set_handle(q)``.
    """

    follows_handle: ClassVar[bool] = False

    def reset(self, seed: int | None = None) -> None:  # noqa: B027 - stateless models need none
        """Start a new trial (seeded where the model is random)."""

    @abstractmethod
    def torque(self, t: float, x: np.ndarray, xi: np.ndarray, xi_star: np.ndarray) -> np.ndarray:
        """u_h at time t."""


class _ErrorPush(Participant):
    """A person who pushes like a PD spring on an error e: u_h = k_p e_p + k_v e_v."""

    def __init__(self, kp, kv=0.0):
        self.kp = np.asarray(kp, dtype=float)
        self.kv = np.asarray(kv, dtype=float)

    def _push(self, e: np.ndarray) -> np.ndarray:
        n = e.shape[0] // 2
        return self.kp * e[:n] + self.kv * e[n:]


class IdealParticipant(_ErrorPush):
    """The observation model (Eq. 5): u_h = k_p e_p + k_v e_v with e = ξ(θ*) − ξ(θ) (Eq. 4)."""

    def torque(self, t, x, xi, xi_star):
        return self._push(xi_star - xi)


class ActualParticipant(_ErrorPush):
    """The human of Section 6.2: pushes by the actual error ξ(θ*) − x, not the trajectory error."""

    def torque(self, t, x, xi, xi_star):
        return self._push(xi_star - x)


class Intermittent(Participant):
    """A person who corrects only when it matters: wraps a model, starts pushing once its torque
    exceeds ``start`` (N·m) and lets go once it falls below ``stop`` (hysteresis, stop < start).

    With it a simulated person makes distinct corrections that can be counted (Section 6.2-6.3).
    """

    def __init__(self, model: Participant, start: float, stop: float):
        if not 0 <= stop < start:
            raise InputError(f"Intermittent: need 0 <= stop < start (N·m), got {stop}, {start}")
        self.model, self.start, self.stop = model, float(start), float(stop)
        self.pushing = False

    def reset(self, seed: int | None = None) -> None:
        self.model.reset(seed)
        self.pushing = False

    def torque(self, t, x, xi, xi_star):
        u = self.model.torque(t, x, xi, xi_star)
        size = float(np.sqrt(np.dot(u, u)))
        self.pushing = size > (self.stop if self.pushing else self.start)
        return u if self.pushing else np.zeros_like(u)


def realistic_push(t, x, xi_star, seen, state, clock, p, gains, lag, draws, out) -> Need:
    """One tick of the realistic person (``RealisticParticipant``'s model), in place on its
    packed state (named by ``person.kernel``'s ``TRAIT``, ``GAIN``, ``LAG``, ``SEEN``,
    ``COUNTER``, ``CLOCK``): remember the error they expect from what they see now,
    ê = e_p + predict·e_v (e = ξ* − x), look at the one they saw ``delay`` ago, take hold or let
    go by it (hysteresis; a correction lasts at most ``hold``, the next starts ``pause`` after
    letting go), and while holding push towards where the displayed point will be

        u ← u + a (clip(kp ê + kv ξ*_v, ±strength) − u)
        ν ← ν + a (w σ g − ν),  σ = noise + noise_rel |u|,   u_h = u − kv q̇ + ν

    (a the muscle's lag per tick, w a standard normal, g the gain that keeps the lagged noise's
    σ); off the handle u_h = 0 exactly and u, ν restart from 0. Returns ``Need.DONE``, or,
    having changed nothing, what it needs first (room, draws)."""
    n, cap = gains.shape[1], seen.shape[0]
    person = named(p, PERSON)
    head, count = state[COUNTER.head], state[COUNTER.count]
    if count == cap:
        return Need.ROOM
    if state[COUNTER.draw] >= len(draws):
        return Need.DRAWS
    row = seen[(head + count) % cap]
    expected = xi_star[:n] - x[:n] + person["predict"] * (xi_star[n:2 * n] - x[n:2 * n])
    row[SEEN.t], row[SEEN.dist] = t, np.sqrt(np.sum(expected ** 2))
    count += 1
    then = t - person["delay"] + 1e-9  # the newest observation at least ``delay`` old
    while count > 1 and seen[(head + 1) % cap, SEEN.t] <= then:
        head, count = (head + 1) % cap, count - 1
    state[COUNTER.head], state[COUNTER.count] = head, count
    view = seen[head]
    if view[SEEN.t] <= then:
        held = t - clock[CLOCK.since]
        if state[COUNTER.holding]:
            if view[SEEN.dist] < person["release"] or held >= person["hold"]:
                state[COUNTER.holding], clock[CLOCK.since] = 0, t
        elif view[SEEN.dist] > person["engage"] and held >= person["pause"]:
            state[COUNTER.holding], clock[CLOCK.since] = 1, t
    u, noise, a = lag[LAG.u], lag[LAG.noise], person["lag"]
    if not state[COUNTER.holding]:
        u[:] = noise[:] = out[:] = 0.0
        return Need.DONE
    w = draws[state[COUNTER.draw]]
    state[COUNTER.draw] += 1
    kp, kv, strength = gains[GAIN.kp], gains[GAIN.kv], gains[GAIN.strength]
    push = np.clip(kp * expected + kv * xi_star[n:2 * n], -strength, strength)
    u += a * (push - u)
    noise += a * (w * (person["noise"] + person["noise_rel"] * np.abs(u)) * person["gain"] - noise)
    out[:] = u - kv * x[n:2 * n] + noise
    return Need.DONE


class RealisticParticipant(Participant):
    """A person who corrects the robot towards where it should be, the way people do.

    They see the displayed correct trajectory and the robot. A slow, predictable, displayed
    target is tracked without lag (McRuer's precognitive tracking; Pew 1974; Poulton 1974), so
    the push aims at the correct point now; the reaction delay d belongs to the decisions. They
    judge the error they expect by the time they act, extrapolated from the target's and the
    robot's motion over their own delay, ê = (ξ*_p − q) + d·(ξ*_v − q̇) (the operator's
    predictor, ``POPULATION["predict_over_delay"]``). The hand on the handle is a spring-damper
    to that point (Section 6.2: people correct where the robot *is*): a voluntary push,
    limited by their strength and smoothed by the muscles, plus the hand's own viscosity,
    which is immediate:

        u_h = lag_muscle(clip(kp·ê + kv·ξ*_v, ±strength)) − kv·q̇ + noise

    Corrections are intermittent: they take hold when the error they saw d ago, ‖ê‖,
    exceeds ``engage``, and let go once it is below ``release`` or the correction has lasted
    ``hold``; the next one waits at least ``pause``. Off the handle the torque is exactly 0.
    Traits (``Traits``, ``POPULATION``) come from ``seed`` unless given; the noise stream
    continues from trial to trial, ``reset(seed)`` restarts it from a trial seed.
    """

    def __init__(self, seed: int = 0, traits: Traits | None = None, dt: float = 1e-3):
        self.seed = seed
        self.traits = tr = traits if traits is not None else Traits.sample(seed)
        if tr.release >= tr.engage:
            raise InputError("participant: release must be below engage (they let go when close)")
        if tr.delay < 0 or tr.muscle <= 0 or tr.hold <= 0 or tr.pause < 0:
            raise InputError("participant: delay and pause must be >= 0 s, muscle and hold > 0 s")
        self.dt = float(dt)
        self._rng = np.random.default_rng(np.random.SeedSequence([seed, 1]))
        self._gains = np.array([np.array(getattr(tr, row), dtype=float).reshape(-1)
                                for row in GAIN_ROWS])
        self.n = self._gains.shape[1]
        # per-person constants of the tick: the muscle's lag a per tick, and the gain that gives
        # the lagged noise a stationary σ
        a = min(1.0, self.dt / tr.muscle)
        self._p = np.zeros(TRAIT.size)
        person = named(self._p, PERSON)
        for name in ("delay", "release", "engage", "hold", "pause", "noise", "noise_rel",
                     "predict"):
            person[name] = getattr(tr, name)
        person["lag"], person["gain"] = a, math.sqrt((2.0 - a) / a)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self._rng = np.random.default_rng(np.random.SeedSequence([self.seed, 2, seed]))
        cap = 2 * int(math.ceil(self.traits.delay / self.dt)) + 16  # grown if ticks come faster
        self._seen = np.zeros((cap, len(SEEN)))  # one row per tick: SEEN
        self._state = np.zeros(len(COUNTER), dtype=np.int64)
        self._clock = np.full(len(CLOCK), -np.inf)  # no decision yet: free to take hold
        self._lag = np.zeros((len(LAG), self.n))
        self._draws = np.zeros((0, self.n))
        self._effort = 0.0
        self._contact = 0.0

    @property
    def holding(self) -> bool:
        """Whether the person has hold of the handle (pushing)."""
        return bool(self._state[COUNTER.holding])

    @property
    def effort(self) -> float:
        """∫‖u_h‖ dt since the trial began (N·m·s, one nominal ``dt`` per tick): the torque they
        applied, as they feel it, whatever the robot's sensors make of it."""
        return self._effort

    @property
    def contact(self) -> float:
        """Seconds they have had hold of the handle since the trial began (one nominal ``dt``
        per tick held): how long they were correcting, as they feel it, pushing hard or not."""
        return self._contact

    def torque(self, t, x, xi, xi_star):
        out = np.empty(self.n)
        while need := realistic_torque(float(t), x, xi_star, self._seen, self._state,
                                        self._clock, self._p, self._gains, self._lag,
                                        self._draws, out):
            if need == Need.DRAWS:
                self._refill()
            else:
                self._grow_delay_line()
        self._effort += math.sqrt(float(out @ out)) * self.dt
        self._contact += self.dt * float(self._state[COUNTER.holding])
        return out

    def _refill(self) -> None:
        """The next standard normals of the noise stream, 1000 ticks at a time."""
        self._draws = self._rng.normal(0.0, 1.0, (1000, self.n))
        self._state[COUNTER.draw] = 0

    def _grow_delay_line(self) -> None:
        """Twice the room, the observations in order from the start (ticks came faster than
        the nominal period: more of them fit in one delay)."""
        seen, head, count = self._seen, self._state[COUNTER.head], self._state[COUNTER.count]
        grown = np.zeros((2 * seen.shape[0], seen.shape[1]))
        grown[:count] = seen[(head + np.arange(count)) % seen.shape[0]]
        self._seen = grown
        self._state[COUNTER.head] = 0


def spring_push(handle, k, b, max_torque, x) -> np.ndarray:
    """The hand on a spring to the handle: u_h = clip(k (q_handle − q) − b q̇, ±max_torque) on
    each joint whose handle angle is set, 0 where it is NaN."""
    n = handle.shape[0]
    held = ~np.isnan(handle)
    pull = k * (np.where(held, handle, x[:n]) - x[:n]) - b * x[n:]
    return np.where(held, np.clip(pull, -max_torque, max_torque), 0.0)


class VirtualSpringParticipant(Participant):
    """A hand on a spring to a handle set from outside (the browser drag on the twin).

    u_h = ``spring_push``: on each joint whose handle angle is set; 0 on a joint whose angle is
    NaN (the person holds another joint's handle, not this one) and on every joint once
    released (``set_handle(None)``). ``set_handle`` may be called from another thread between
    ticks (it replaces ``spring``, never writes into the one a tick reads); ``reset`` keeps the
    handle. ``spring`` is the packed argument of the compiled tick's kernel
    (``person.kernel.spring_torque``): the rows ``SPRING_ROWS``.
    """

    follows_handle = True

    def __init__(self, k=8.0, b=0.1, max_torque=3.0, n_joints: int = 3):
        self.n = n_joints
        rows = [np.full(n_joints, np.nan)] + [
            np.broadcast_to(np.asarray(v, dtype=float), (n_joints,)) for v in (k, b, max_torque)]
        self.spring = np.array(rows)

    def set_handle(self, q) -> None:
        """Where the handle is (rad; NaN for a joint not held), or None when the person lets go."""
        spring = self.spring.copy()
        if q is None:
            spring[SPRING.handle] = np.nan
        else:
            q = np.asarray(q, dtype=float)
            if q.shape != (self.n,) or np.any(np.isinf(q)):
                raise InputError(f"handle position must be {self.n} angles in rad (NaN: not "
                                 f"held), got {q!r}")
            spring[SPRING.handle] = q
        self.spring = spring

    @property
    def handle(self) -> np.ndarray | None:
        h = self.spring[SPRING.handle]
        return None if np.all(np.isnan(h)) else h.copy()

    def reset(self, seed: int | None = None) -> None:
        """A new trial does not move the person's hand: the handle stays where it is."""

    def torque(self, t, x, xi, xi_star):
        s = self.spring
        return spring_push(s[SPRING.handle], s[SPRING.k], s[SPRING.b], s[SPRING.max_torque], x)


def make_participant(kind: str, *, seed: int, dt: float, person: tuple = ()):
    """The simulated person by name (serve's controller child and the simulated studies both
    call it).

    Parameters
    ----------
    kind : str
        "none" (a real person, or nobody: None), "spring" (``VirtualSpringParticipant``, the
        browser's drag) or "realistic" (``RealisticParticipant``, whose individual differences
        come from ``seed``).
    seed : int
        The realistic person's traits and noise.
    dt : float
        The control period, s.
    person : tuple
        Changes to the population the realistic person is drawn from, ((trait, (median, σ)),
        ...) (``person.population.population``; empty: ``POPULATION`` as it is).

    Returns
    -------
    Participant or None
    """
    if kind == "none":
        return None
    if kind == "spring":
        return VirtualSpringParticipant()
    if kind == "realistic":
        traits = Traits.sample(seed, population(dict(person)))
        return RealisticParticipant(seed, traits=traits, dt=dt)
    raise InputError(f"unknown participant {kind!r}; choose 'spring', 'realistic' or 'none'")
