"""Simulated participants: models of how a person pushes the robot.

Each returns the human torque u_h from what the person sees: the robot's state x, the robot's
desired state ξ(θ) and the correct state ξ(θ*).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from hardware._compiled import (
    COUNTER,
    GAIN,
    GAIN_ROWS,
    LAG,
    PERSON,
    SEEN,
    TRAIT,
    Need,
    realistic_torque,
)
from hardware.layout import named
from lqrl.errors import InputError


class Participant(ABC):
    """A simulated person. ``reset(seed)`` starts a trial; ``torque`` is called every tick."""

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


@dataclass(frozen=True)
class Traits:
    """One simulated person's individual characteristics (SI units, per joint where arrays).

    delay: reaction delay (s): the person acts on what they saw ``delay`` s ago.
    kp, kv: how hard they push per rad of position error, and per rad/s: towards the correct
        velocity (voluntary) and against the handle's velocity (the arm's viscosity).
    strength: the most torque they apply at each joint (N·m).
    engage, release: they take hold once the position error ‖e_p‖ exceeds ``engage`` (rad) and
        let go once it falls below ``release`` (hysteresis, release < engage).
    muscle: time constant (s) of the first-order lag between intent and torque.
    noise, noise_rel: motor noise, σ = noise + noise_rel·|u| (N·m), low-passed with ``muscle``.
    """

    delay: float
    kp: np.ndarray
    kv: np.ndarray
    strength: np.ndarray
    engage: float
    release: float
    muscle: float
    noise: float
    noise_rel: float

    @classmethod
    def sample(cls, seed: int) -> Traits:
        """A person from the population: log-normal spreads around typical values."""
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7EA175]))

        def spread(value, sigma, size=None):
            return np.asarray(value) * rng.lognormal(0.0, sigma, size)

        kp = spread(4.0, 0.3) * spread(1.0, 0.1, 3)  # an overall vigour, then per joint
        release = float(spread(0.06, 0.25))
        return cls(
            delay=float(np.clip(rng.normal(0.2, 0.03), 0.12, 0.35)),
            kp=kp,
            kv=kp * float(spread(0.1, 0.3)),
            strength=spread(1.0, 0.25) * np.array([2.0, 2.0, 1.5]),
            engage=release * float(spread(2.5, 0.2)),
            release=release,
            muscle=float(spread(0.04, 0.25)),
            noise=float(spread(0.02, 0.3)),
            noise_rel=float(spread(0.08, 0.3)),
        )


def realistic_push(t, x, xi_star, seen, state, p, gains, lag, draws, out) -> Need:
    """One tick of the realistic person (``RealisticParticipant``'s model), in place on its
    packed state (named by ``hardware._compiled``'s ``TRAIT``, ``GAIN``, ``LAG``, ``SEEN``,
    ``COUNTER``): remember what they see now, look at what they saw ``delay`` ago, take hold or
    let go by the error then (hysteresis), and push

        u ← u + a (clip(kp (ξ*_p,then − q) + kv ξ*_v,then, ±strength) − u)
        ν ← ν + a (w σ g − ν),  σ = noise + noise_rel |u|,   u_h = u − kv q̇ + ν

    while holding (a the muscle's lag per tick, w a standard normal, g the gain that keeps the
    lagged noise's σ); once let go, u and ν fade with the lag and u_h = u + ν. Returns
    ``Need.DONE``, or, having changed nothing, what it needs first (room, draws)."""
    n, cap = gains.shape[1], seen.shape[0]
    person = named(p, PERSON)
    head, count = state[COUNTER.head], state[COUNTER.count]
    if count == cap:
        return Need.ROOM
    if state[COUNTER.draw] >= len(draws):
        return Need.DRAWS
    xi = slice(SEEN.xi, SEEN.xi + 2 * n)
    row = seen[(head + count) % cap]
    row[SEEN.t], row[SEEN.dist] = t, np.sqrt(np.sum((xi_star[:n] - x[:n]) ** 2))
    row[xi] = xi_star[:2 * n]
    count += 1
    then = t - person["delay"] + 1e-9  # the newest observation at least ``delay`` old
    while count > 1 and seen[(head + 1) % cap, SEEN.t] <= then:
        head, count = (head + 1) % cap, count - 1
    state[COUNTER.head], state[COUNTER.count] = head, count
    view = seen[head]
    if view[SEEN.t] <= then:
        if state[COUNTER.holding] and view[SEEN.dist] < person["release"]:
            state[COUNTER.holding] = 0
        elif not state[COUNTER.holding] and view[SEEN.dist] > person["engage"]:
            state[COUNTER.holding] = 1
    kp, kv, strength = gains[GAIN.kp], gains[GAIN.kv], gains[GAIN.strength]
    u, noise, a = lag[LAG.u], lag[LAG.noise], person["lag"]
    if state[COUNTER.holding]:
        w = draws[state[COUNTER.draw]]
        state[COUNTER.draw] += 1
        seen_xi = view[xi]
        push = np.clip(kp * (seen_xi[:n] - x[:n]) + kv * seen_xi[n:], -strength, strength)
        u += a * (push - u)
        noise += a * (w * (person["noise"] + person["noise_rel"] * np.abs(u)) * person["gain"]
                      - noise)
        out[:] = u - kv * x[n:2 * n] + noise
    else:
        u -= a * u
        noise -= a * noise
        out[:] = u + noise
    return Need.DONE


class RealisticParticipant(Participant):
    """A person who pushes the robot towards where it should be, the way people do.

    The person sees the correct trajectory and the robot, with a reaction delay d. Their hand
    on the handle acts as a spring-damper pulling towards the correct point they saw d ago
    (Section 6.2: people correct where the robot *is*): a voluntary push, limited by their
    strength and smoothed by the muscles, plus the arm's own viscosity, which is immediate:

        push = clip(kp·(ξ*_p(t − d) − q) + kv·ξ*_v(t − d), ±strength)
        u_h  = lag_muscle(push) − kv·q̇ + noise,  noise = lag_muscle(N(0, noise + noise_rel·|u|))

    while holding; once they let go the push fades with the muscle lag and the viscosity is
    gone (the hand is off the handle).

    Holding is decided on the delayed view too: they take hold when the error they saw,
    ‖ξ*_p(t − d) − q(t − d)‖, exceeds ``engage`` and let go once it is below ``release``.
    Traits come from ``seed`` (``Traits.sample``) unless given; the noise stream continues from
    trial to trial, ``reset(seed)`` restarts it from a trial seed.
    """

    def __init__(self, seed: int = 0, traits: Traits | None = None, dt: float = 1e-3):
        self.seed = seed
        self.traits = tr = traits if traits is not None else Traits.sample(seed)
        if tr.release >= tr.engage:
            raise InputError("participant: release must be below engage (they let go when close)")
        if tr.delay < 0 or tr.muscle <= 0:
            raise InputError("participant: delay must be >= 0 s and muscle > 0 s")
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
        person["delay"], person["release"], person["engage"] = tr.delay, tr.release, tr.engage
        person["lag"], person["gain"] = a, math.sqrt((2.0 - a) / a)
        person["noise"], person["noise_rel"] = tr.noise, tr.noise_rel
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self._rng = np.random.default_rng(np.random.SeedSequence([self.seed, 2, seed]))
        cap = 2 * int(math.ceil(self.traits.delay / self.dt)) + 16  # grown if ticks come faster
        self._seen = np.zeros((cap, SEEN.xi + 2 * self.n))  # one row per tick: SEEN
        self._state = np.zeros(len(COUNTER), dtype=np.int64)
        self._lag = np.zeros((len(LAG), self.n))
        self._draws = np.zeros((0, self.n))

    @property
    def holding(self) -> bool:
        """Whether the person has hold of the handle (pushing)."""
        return bool(self._state[COUNTER.holding])

    def torque(self, t, x, xi, xi_star):
        out = np.empty(self.n)
        while need := realistic_torque(float(t), x, xi_star, self._seen, self._state, self._p,
                                        self._gains, self._lag, self._draws, out):
            if need == Need.DRAWS:  # standard normals, 1000 ticks at a time
                self._draws = self._rng.normal(0.0, 1.0, (1000, self.n))
                self._state[COUNTER.draw] = 0
            else:
                self._grow_delay_line()
        return out

    def _grow_delay_line(self) -> None:
        """Twice the room, the observations in order from the start (ticks came faster than
        the nominal period: more of them fit in one delay)."""
        seen, head, count = self._seen, self._state[COUNTER.head], self._state[COUNTER.count]
        grown = np.zeros((2 * seen.shape[0], seen.shape[1]))
        grown[:count] = seen[(head + np.arange(count)) % seen.shape[0]]
        self._seen = grown
        self._state[COUNTER.head] = 0


class VirtualSpringParticipant(Participant):
    """A hand on a spring to a handle set from outside (the browser drag on the twin).

    u_h = clip(k (q_handle − q) − b q̇, ±max_torque) while a handle is set; 0 once released
    (``set_handle(None)``). ``set_handle`` may be called from another thread between ticks;
    ``reset`` keeps the handle.
    """

    def __init__(self, k=8.0, b=0.1, max_torque=3.0, n_joints: int = 3):
        self.k = np.broadcast_to(np.asarray(k, dtype=float), (n_joints,)).copy()
        self.b = np.broadcast_to(np.asarray(b, dtype=float), (n_joints,)).copy()
        self.max_torque = np.broadcast_to(np.asarray(max_torque, float), (n_joints,)).copy()
        self.n = n_joints
        self._handle: np.ndarray | None = None

    def set_handle(self, q) -> None:
        """Where the handle is (rad), or None when the person lets go."""
        if q is None:
            self._handle = None
            return
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,) or not np.all(np.isfinite(q)):
            raise InputError(f"handle position must be {self.n} finite angles in rad, got {q!r}")
        self._handle = q.copy()

    @property
    def handle(self) -> np.ndarray | None:
        return None if self._handle is None else self._handle.copy()

    def reset(self, seed: int | None = None) -> None:
        """A new trial does not move the person's hand: the handle stays where it is."""

    def torque(self, t, x, xi, xi_star):
        h = self._handle
        if h is None:
            return np.zeros(self.n)
        n = self.n
        return np.clip(self.k * (h - x[:n]) - self.b * x[n:], -self.max_torque, self.max_torque)
