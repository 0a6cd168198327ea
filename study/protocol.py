"""What a study runs: strategies, tasks (θ0 → θ*), the cost of Eq. 3, timing, the questionnaire.

The default is the paper's study (Section 7, ``study/protocols/paper.toml``); any other protocol
is a TOML file of the same shape. A bad file gets one ``InputError`` naming the file, the key and
what is wrong. ``Protocol.trial_spec(strategy, task)`` is what the controller runs.

Whatever the reader accepts can run: it checks, before any study file exists, what the 1 kHz
loop, the plan, the participant display and the figures will need (the bounds below): dt is
the loop's period, a trial's samples fit in memory, windows and ramps are > 0, counts and
scales are ones a session can go through, θ stays in a range the trajectory (Eq. 2) can be
evaluated in, and every string shown to a person is plain text.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, ClassVar

import numpy as np
from pydantic import (
    AfterValidator,
    BeforeValidator,
    Field,
    ValidationInfo,
    create_model,
    field_validator,
    model_validator,
)

from hardware.control.samples import sample_dtype
from hardware.control.trial import FAMILIES, TrialSpec
from lqrl import config
from lqrl.config import Refused, Table, either, shown
from lqrl.errors import InputError, one_line
from lqrl.learning import LearningRule, TimingRule
from lqrl.lqr import joint_space_model, lqr
from lqrl.strategies import STRATEGIES

PAPER = Path(__file__).with_name("protocols") / "paper.toml"


#: what LQR+L learns in a task (``[tasks.<name>] learn``): every parameter of θ in one tick;
#: only the path's shape (all but the family's rate g); only the timing g. The authors' study
#: program learned shape and timing in separate, key-toggled modes (docs/design.md §4).
LEARN_MODES = ("both", "shape", "timing")

# --- the bounds of a protocol that can run ---------------------------------------------------
#: study.dt: the controller's period (``hardware.realtime.process.RealtimeLoop``'s 1 kHz loop)
LOOP_PERIOD = 1e-3
#: a trial's samples in memory (the controller's rows and the stored samples: two records of
#: ``hardware.control.samples.sample_dtype`` a tick): 1 GiB is ~34 min of 1 kHz samples
MAX_TRIAL_BYTES = 2**30
MAX_PRACTICE = 10  # study.practice_trials: familiarisation trials per condition
MAX_TASKS = 12
MAX_ITEMS = 50  # questionnaire items
MAX_SCALE_POINTS = 11  # an item is a row of buttons, one per point of its scale
#: |θ_i| (rad, rad/s): far beyond any joint's range and any rate a person can follow, and far
#: from where sin, cos and the cost of Eq. 3 lose their precision or overflow
MAX_THETA = 100.0
MAX_NAME = 64  # characters of a name, id, anchor or topic
MAX_TEXT = 500  # characters of a questionnaire item's text
MAX_DEFORM_WINDOW = 10.0  # s: strategies.deform.window (the authors' is 1 s)
#: task names that mean something else in analyze's and power's tables (the over-all-tasks rows)
RESERVED_TASKS = ("all",)
#: strategy options that are divided by or sized from, so must be > 0 (the rest: >= 0)
POSITIVE_OPTIONS = {"share": {"ramp"}, "deform": {"window"}}
MAX_DEMOGRAPHICS = 12  # fields asked at registration
MAX_CHOICES = 20  # choices of one field (a row of options in the console)
#: a demographic field's name: a BIDS participants.tsv column (lowercase letters, digits, _)
DEMOGRAPHIC_NAME = re.compile(r"[a-z][a-z0-9_]*")
#: the participants table's own columns (``study.codebook``'s participants table, the BIDS
#: participants.tsv): a demographic field may not take their names
RESERVED_COLUMNS = ("participant", "participant_id", "code", "number", "synthetic", "seed",
                    "created_at")
#: columns BIDS defines for participants.tsv: their values must be BIDS's (the validator checks
#: them); ``age`` is a number of years there, so a protocol asks ``age_range`` instead
BIDS_COLUMNS = {"sex": ("female", "male", "other"),
                "handedness": ("left", "right", "ambidextrous")}
BIDS_NUMERIC = ("age",)
#: the answer always offered beside a field's choices; stored as missing (n/a), never as text
PREFER_NOT = "prefer not to say"
_MARKUP = re.compile(r"<\s*[A-Za-z!/?]|&#?\w+;")  # an HTML tag, comment or entity


@dataclass(frozen=True)
class Task:
    name: str
    theta0: tuple[float, ...]
    theta_star: tuple[float, ...]
    recorded: bool = True
    learn: str = "both"  # LEARN_MODES: which parameters LQR+L learns in this task


@dataclass(frozen=True)
class Item:
    """One questionnaire item; ``reverse`` items are reverse-worded (score = 8 − value on 1..7)."""

    id: str
    text: str
    scale: tuple[int, int] = (1, 7)
    reverse: bool = False
    anchors: tuple[str, str] = ("strongly disagree", "strongly agree")
    topic: str = ""


@dataclass(frozen=True)
class Demographic:
    """One field asked at registration (``[[demographics]]``): a fixed set of choices, never
    free text, so nothing stored can name a person; "prefer not to say" (``PREFER_NOT``) is
    always offered too and stored as missing."""

    name: str  # the column in the participants table and BIDS participants.tsv
    label: str  # what the console shows
    choices: tuple[str, ...]


@dataclass(frozen=True)
class Protocol:
    name: str
    strategies: list[str]
    tasks: dict[str, Task]
    Q: np.ndarray
    R: np.ndarray
    interaction_threshold: float
    duration: float
    ramp: float
    questionnaire: list[Item]
    family: str = "wrist"
    dt: float = 1e-3
    practice_trials: int = 1
    inertia: tuple[float, ...] = ()
    damping: tuple[float, ...] = ()
    strategy_options: dict[str, dict] = field(default_factory=dict)
    demographics: tuple[Demographic, ...] = ()
    source: str = "paper"

    # --- derived -------------------------------------------------------------------------
    @property
    def recorded_tasks(self) -> list[str]:
        return [name for name, task in self.tasks.items() if task.recorded]

    @property
    def practice_tasks(self) -> list[str]:
        """Tasks that are never recorded (e.g. "training"): run once at the start."""
        return [name for name, task in self.tasks.items() if not task.recorded]

    def item(self, item_id: str) -> Item:
        for it in self.questionnaire:
            if it.id == item_id:
                return it
        raise InputError(
            f"unknown questionnaire item {item_id!r}; the protocol's items are: "
            + ", ".join(it.id for it in self.questionnaire)
        )

    def demographic(self, name: str) -> Demographic:
        for d in self.demographics:
            if d.name == name:
                return d
        raise InputError(
            f"unknown demographic field {name!r}; the protocol's fields are: "
            + (", ".join(d.name for d in self.demographics) or "none"))

    def gain(self) -> np.ndarray:
        """The LQR gain K (n × 2n) of Eq. 12 on the linearised plant, from this protocol's Q, R."""
        return self._gain.copy()

    @functools.cached_property
    def _gain(self) -> np.ndarray:  # solved once per protocol: every trial spec needs it
        A, B = joint_space_model(self.inertia, self.damping)
        K, _, _ = lqr(A, B, self.Q, self.R)
        return K

    def trial_spec(self, strategy: str, task: str) -> TrialSpec:
        if strategy not in self.strategies:
            raise InputError(
                f"strategy {strategy!r} is not in protocol {self.name!r}: {self.strategies}"
            )
        if task not in self.tasks:
            raise InputError(f"task {task!r} is not in protocol {self.name!r}: {list(self.tasks)}")
        t = self.tasks[task]
        options = json.loads(json.dumps(self.strategy_options.get(strategy, {})))
        if strategy == "lqrl" and t.learn != "both":
            options["alpha"] = self.learning_rates(options.get("alpha", 1.0), t.learn)
        if "kp" in options:  # this strategy's own PD gain: u_r = Kp (q_d − q) + Kd (q̇_d − q̇)
            gain = np.hstack([np.diag(options.pop("kp")), np.diag(options.pop("kd"))])
        else:
            gain = self.gain()
        return TrialSpec(
            strategy=strategy,
            theta0=t.theta0,
            theta_star=t.theta_star,
            gain=tuple(tuple(float(v) for v in row) for row in gain),
            family=self.family,
            strategy_options=options,
            duration=self.duration,
            ramp=self.ramp,
            interaction_threshold=self.interaction_threshold,
            dt=self.dt,
            label=f"{strategy}/{task}",
        )

    def learning_rates(self, alpha, learn: str) -> list[float]:
        """Eq. 9's α per parameter in learning mode ``learn`` (``LEARN_MODES``): the protocol's
        α with the parameters the mode does not learn set to 0 (frozen)."""
        family = FAMILIES[self.family]()
        rates = np.broadcast_to(np.asarray(alpha, dtype=float), (family.n_params,)).copy()
        timed = np.zeros(family.n_params, dtype=bool)
        if family.rate_index is not None:
            timed[family.rate_index] = True
        if learn != "both":
            rates[timed if learn == "shape" else ~timed] = 0.0
        return rates.tolist()

    # --- storage -------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The protocol as plain data (the TOML's shape), as stored with a study; without
        demographics the key is left out (such a protocol is stored, and fingerprinted, as it
        was before protocols had them)."""
        out = {
            "study": {
                "name": self.name,
                "family": self.family,
                "strategies": list(self.strategies),
                "duration": self.duration,
                "ramp": self.ramp,
                "practice_trials": self.practice_trials,
                "interaction_threshold": self.interaction_threshold,
                "dt": self.dt,
            },
            "cost": {"Q": self.Q.tolist(), "R": self.R.tolist()},
            "plant": {"inertia": list(self.inertia), "damping": list(self.damping)},
            "tasks": {
                n: {"theta0": list(t.theta0), "theta_star": list(t.theta_star),
                    "recorded": t.recorded, "learn": t.learn}
                for n, t in self.tasks.items()
            },
            "strategies": json.loads(json.dumps(self.strategy_options)),
            "questionnaire": [
                {"id": i.id, "text": i.text, "scale": list(i.scale), "reverse": i.reverse,
                 "anchors": list(i.anchors), "topic": i.topic}
                for i in self.questionnaire
            ],
        }
        if self.demographics:
            out["demographics"] = [{"name": d.name, "label": d.label, "choices": list(d.choices)}
                                   for d in self.demographics]
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    @property
    def fingerprint(self) -> str:
        """sha256 of the canonical protocol: two protocols run the same study iff equal."""
        return hashlib.sha256(self.to_json().encode()).hexdigest()[:16]


# --- reading --------------------------------------------------------------------------------
# The file's typed definition (lqrl.config): the tables below, one model each, whose rules are
# the bounds above. Lengths that depend on the family (n joints, m parameters of θ) come from
# the validation context (``_context``); docs/protocol.schema.json is generated from them.


def _plain(value: str, limit: int) -> str:
    """``value`` if it is plain text a page or a figure can show as it is: printable, no HTML
    markup, at most ``limit`` characters."""
    if not value.isprintable():
        raise Refused(f"expected plain text on one line, got {shown(value[:40])}")
    if _MARKUP.search(value):
        raise Refused(f"expected plain text, not HTML markup, got {shown(value[:40])}")
    if len(value) > limit:
        raise Refused(f"expected at most {limit} characters, got {len(value)}")
    return value


def _required(value: str, limit: int) -> str:
    if not value.strip():
        raise Refused(f"expected a non-empty string, got {shown(value)}")
    return _plain(value, limit)


def _name(value: str) -> str:
    return _required(value, MAX_NAME)


def _text(value: str) -> str:
    return _required(value, MAX_TEXT)


def _optional_name(value: str) -> str:
    return _plain(value, MAX_NAME)


Name = Annotated[str, Field(max_length=MAX_NAME), AfterValidator(_name)]
Plain = Annotated[str, Field(max_length=MAX_NAME), AfterValidator(_optional_name)]


def _vector(size: str | int, *, positive: bool = False, limit: float | None = None,
            minimum: str | None = None) -> Any:
    """A list of ``size`` numbers (an int, or "joints"/"params": the family's n or m);
    ``minimum``: the words when a value is below 0."""
    def check(value: list[float], info: ValidationInfo) -> list[float]:
        n = size if isinstance(size, int) else info.context[size]
        if len(value) != n:
            raise Refused(f"expected {n} numbers, got {len(value)}")
        if positive and min(value) <= 0:
            raise Refused(f"values must be > 0, got {shown(value)}")
        if minimum is not None and min(value) < 0:
            raise Refused(minimum)
        if limit is not None and max(abs(v) for v in value) > limit:
            raise Refused(f"values must be within ±{limit:g}, got {shown(value)}")
        return value
    return Annotated[list[float], AfterValidator(check)]


def _is_rows(value) -> str:
    return "rows" if isinstance(value, list) and value and all(
        isinstance(r, list) for r in value) else "diagonal"


#: a size × size matrix as its rows, or its diagonal as one list (``Cost``)
Matrix = either(_is_rows, rows=list[list[float]], diagonal=list[float])
NonNegative = Annotated[float, Field(ge=0)]
Positive = Annotated[float, Field(gt=0)]
#: [strategies.<name>] kp, kd: one gain per joint
Gains = _vector("joints", minimum="gains must be >= 0")


def _at_most(limit: int, noun: str):
    """At most ``limit`` entries (``noun``: what they are)."""
    def check(value):
        if len(value) > limit:
            raise Refused(f"at most {limit} {noun}, got {len(value)}")
        return value
    return AfterValidator(check)


class StudyTable(Table):
    """[study]: what is run, and how long."""

    name: Name = Field(description="the study's name")
    family: str = Field("wrist", description="the trajectory family ξ(θ, t): " +
                        ", ".join(FAMILIES))
    strategies: list[str] = Field(description="the strategies compared, in the order of the "
                                  "paper's table: " + ", ".join(
                                      k for k, v in STRATEGIES.items() if v.realtime))
    duration: Positive = Field(description="s per trial")
    ramp: NonNegative = Field(0.0, description="s of start-up ramp (no learning, no "
                              "interaction), shorter than the trial")
    practice_trials: Annotated[int, Field(ge=0, le=MAX_PRACTICE)] = Field(
        1, description="familiarisation trials per condition, before its recorded one")
    interaction_threshold: NonNegative = Field(0.01, description="N·m: ‖u_h‖ above this "
                                               "counts as interacting")
    dt: Positive = Field(LOOP_PERIOD, description=f"s, the controller's period: "
                         f"{LOOP_PERIOD} (1 kHz)")

    @field_validator("family")
    @classmethod
    def _family(cls, name: str) -> str:
        if name not in FAMILIES:
            raise Refused(f"unknown family {shown(name)}; known: {', '.join(FAMILIES)}")
        return name

    @field_validator("strategies")
    @classmethod
    def _strategies(cls, names: list[str]) -> list[str]:
        if not names:
            raise Refused("expected a non-empty list of names, got []")
        for s in names:
            if s not in STRATEGIES:
                raise Refused(f"unknown strategy {shown(s)}; known: {', '.join(STRATEGIES)}")
            if not STRATEGIES[s].realtime:
                raise Refused(f"{s!r} cannot run in the 1 kHz loop (simulation only); use one "
                              "of: " + ", ".join(k for k, v in STRATEGIES.items() if v.realtime))
        if len(set(names)) != len(names):
            raise Refused("a strategy is listed twice")
        return names

    @model_validator(mode="after")
    def _runs(self, info: ValidationInfo):
        if self.ramp >= self.duration:
            raise Refused(f"must be shorter than the trial ({self.duration} s), got "
                          f"{self.ramp}", "ramp")
        if abs(self.dt - LOOP_PERIOD) > 1e-12:
            raise Refused(f"must be the controller loop's period, {LOOP_PERIOD} s (1 kHz), got "
                          f"{self.dt}", "dt")
        row = 2 * sample_dtype(info.context["joints"], info.context["params"]).itemsize
        ticks = round(self.duration / self.dt)
        if ticks * row > MAX_TRIAL_BYTES:
            raise Refused(f"a trial of {self.duration:g} s holds {ticks:,} samples, "
                          f"{ticks * row / 2**30:,.1f} GiB in memory; at most "
                          f"{MAX_TRIAL_BYTES / 2**30:g} GiB "
                          f"({MAX_TRIAL_BYTES // row * self.dt:,.0f} s)", "duration")
        return self


class Cost(Table):
    """[cost]: Eq. 3's weights, L = ‖x − ξ(θ*)‖²_Q + ‖u_r‖²_R, which also give the LQR gain
    (Eq. 12); each a symmetric matrix (2n × 2n, n × n) or its diagonal."""

    Q: Matrix = Field(description="2n × 2n, positive semidefinite, or its diagonal")
    R: Matrix = Field(description="n × n, positive definite, or its diagonal")

    @model_validator(mode="after")
    def _definite(self, info: ValidationInfo):
        n = info.context["joints"]
        Q, R = _matrix(self.Q, 2 * n, "Q"), _matrix(self.R, n, "R")
        if np.any(np.linalg.eigvalsh(Q) < 0):
            raise Refused("must be positive semidefinite", "Q")
        if np.any(np.linalg.eigvalsh(R) <= 0):
            raise Refused("must be positive definite", "R")
        return self


def _matrix(value: list, size: int, key: str) -> np.ndarray:
    """The size × size symmetric matrix a ``Matrix`` value writes."""
    if _is_rows(value) == "rows":
        if len(value) != size or any(len(row) != size for row in value):
            raise Refused(f"expected a {size}x{size} matrix (or its diagonal, {size} "
                          f"numbers), got {len(value)} rows of "
                          f"{'/'.join(str(n) for n in sorted({len(r) for r in value}))}", key)
        arr = np.array(value, dtype=float)
    elif len(value) != size:
        raise Refused(f"expected {size} numbers (the diagonal), got {len(value)}", key)
    else:
        arr = np.diag(np.array(value, dtype=float))
    if not np.allclose(arr, arr.T):
        raise Refused("must be symmetric", key)
    return arr


class Plant(Table):
    """[plant]: the gravity-compensated joints, linearised (Eq. 1): M q̈ = u − b q̇."""

    inertia: _vector("joints", positive=True) = Field(description="kg·m², one per joint")
    damping: _vector("joints", minimum="must be >= 0") = Field(
        None, description="N·m·s/rad, one per joint (default 0)")


class TaskTable(Table):
    """[tasks.<name>]: θ0 → θ*, and what LQR+L learns there."""

    theta0: _vector("params", limit=MAX_THETA) = Field(description="the robot's initial θ")
    theta_star: _vector("params", limit=MAX_THETA) = Field(description="the θ the person "
                                                           "wants")
    recorded: bool = Field(True, description="false: a practice task, never recorded")
    learn: str = Field("both", description="what LQR+L learns: " + ", ".join(LEARN_MODES))

    @field_validator("learn")
    @classmethod
    def _learn(cls, learn: str, info: ValidationInfo) -> str:
        if learn not in LEARN_MODES:
            raise Refused(f"expected one of {', '.join(LEARN_MODES)}, got {shown(learn)}")
        if learn != "both" and info.context["rate_index"] is None:
            raise Refused(f"family {info.context['family']!r} has no timing parameter; use "
                          'learn = "both"')
        return learn


class Timing(Table):
    """[strategies.lqrl] timing: the rate g moved by ±step a tick, kept within bounds."""

    step: Positive = TimingRule.step
    bounds: _vector(2, positive=True) = list(TimingRule.bounds)

    @model_validator(mode="after")
    def _ordered(self):
        if self.bounds[0] >= self.bounds[1]:
            raise Refused(f"lower bound must be below the upper, got {shown(self.bounds)}",
                          "bounds")
        return self


def _sparse(k: int, info: ValidationInfo) -> int:
    if k > info.context["params"]:
        raise Refused(f"must be at most the {info.context['params']} parameters of θ, got {k}")
    return k


def _deform_window(window: float) -> float:
    if window > MAX_DEFORM_WINDOW:
        raise Refused(f"must be at most {MAX_DEFORM_WINDOW:g} s (Deform reshapes the whole "
                      f"window within a 1 ms tick), got {window:g}")
    return window


def _number_or_vector(number: Any, vector: Any) -> Any:
    return either(lambda v: "vector" if isinstance(v, list) else "number",
                  number=number, vector=vector)


#: the type of each LQR+L option that is not a plain number >= 0
_LQRL_OPTIONS = {
    "alpha": _number_or_vector(NonNegative, _vector(
        "params", minimum="learning rates must be >= 0")),
    "lower": _number_or_vector(float, _vector("params")),
    "upper": _number_or_vector(float, _vector("params")),
    "timing": Timing,
    "sparse": Annotated[int, Field(ge=1), AfterValidator(_sparse)],
}


class StrategyOptions(Table):
    """[strategies.<name>]: the options of one strategy (its constructor's keywords; LQR+L's
    are ``LearningRule``'s), and optionally its own PD gain."""

    kp: Gains = Field(None, description="N·m/rad per joint: a PD gain instead of the LQR gain")
    kd: Gains = Field(None, description="N·m·s/rad per joint (with kp)")

    @model_validator(mode="after")
    def _both_gains(self):
        if (self.kp is None) != (self.kd is None):
            raise Refused("give both kp and kd (a PD gain for this strategy), or neither (the "
                          "LQR gain)", "kd" if self.kd is None else "kp")
        return self

    def options(self) -> dict:
        """The options written, as plain data (``Protocol.strategy_options``)."""
        out = {}
        for key in (k for k in type(self).model_fields if k in self.model_fields_set):
            value = getattr(self, key)
            out[key] = value.model_dump() if isinstance(value, Timing) else value
        return out


def _option_type(strategy: str, key: str) -> Any:
    if strategy == "lqrl" and key in _LQRL_OPTIONS:
        return _LQRL_OPTIONS[key]
    if strategy == "deform" and key == "window":
        return Annotated[Positive, AfterValidator(_deform_window)]
    return Positive if key in POSITIVE_OPTIONS.get(strategy, ()) else NonNegative


def _options_model(name: str) -> type[StrategyOptions]:
    """The table of ``name``'s options: its constructor's keywords (LearningRule's for LQR+L,
    except the private ones; dt comes from the study)."""
    if name == "lqrl":
        keys = [p for p in inspect.signature(LearningRule).parameters if not p.startswith("_")]
    else:  # self, family, theta0, gain, then the options
        keys = [p for p in list(inspect.signature(STRATEGIES[name].__init__).parameters)[4:]
                if p != "dt"]
    return create_model(f"{name.capitalize()}Options", __base__=StrategyOptions,
                        __doc__=f"[strategies.{name}]",
                        **{k: (_option_type(name, k), None) for k in keys})


Strategies = create_model(
    "Strategies", __base__=Table, __doc__="[strategies]: per strategy, its options",
    **{name: (_options_model(name), None) for name, s in STRATEGIES.items() if s.realtime})


def _scale(scale: list[int]) -> list[int]:
    if len(scale) != 2 or scale[0] >= scale[1]:
        raise Refused(f"expected [low, high] whole numbers, got {shown(scale)}")
    if scale[1] - scale[0] + 1 > MAX_SCALE_POINTS:
        raise Refused(f"at most {MAX_SCALE_POINTS} points (one button each), got {shown(scale)}")
    return scale


def _anchors(anchors: list[str]) -> list[str]:
    if len(anchors) != 2:
        raise Refused(f"expected two labels, got {shown(anchors)}")
    for i, a in enumerate(anchors):
        try:
            _plain(a, MAX_NAME)
        except Refused as exc:
            raise Refused(str(exc), i) from None
    return anchors


class ItemTable(Table):
    """[[questionnaire]]: one item, asked after each strategy block."""

    id: Name
    text: Annotated[str, Field(max_length=MAX_TEXT), AfterValidator(_text)]
    scale: Annotated[list[int], AfterValidator(_scale)] = Field(
        [1, 7], description="[low, high] of the scale, one button per point")
    reverse: bool = Field(False, description="reverse-worded: scored high + low − value")
    anchors: Annotated[list[str], AfterValidator(_anchors)] = Field(
        list(Item.anchors), description="the labels of the scale's two ends")
    topic: Plain = Field("", description="the item's topic (its group in the analysis)")


def _demographic_name(name: str) -> str:
    if not DEMOGRAPHIC_NAME.fullmatch(name):
        raise Refused(f"a column name: lowercase letters, digits and _, starting with a "
                      f"letter, got {shown(name)}")
    if name in RESERVED_COLUMNS:
        raise Refused(f"{name!r} is a column of the participants table already")
    if name in BIDS_NUMERIC:
        raise Refused(f"BIDS's {name!r} column is a number; ask ranges as {name}_range")
    return name


def _choices(choices: Any) -> Any:
    if not isinstance(choices, list) or not choices:
        raise Refused(f"expected a non-empty list of choices, got {shown(choices)}")
    if len(choices) > MAX_CHOICES:
        raise Refused(f"at most {MAX_CHOICES} choices, got {len(choices)}")
    for i, c in enumerate(choices):
        if not isinstance(c, str) or not c.strip() or c != c.strip():
            raise Refused(f"a choice is text without surrounding spaces, got {shown(c)}", i)
        try:
            _plain(c, MAX_NAME)
        except Refused as exc:
            raise Refused(str(exc), i) from None
        if c.lower() in ("n/a", PREFER_NOT):
            raise Refused(f"{c!r} is offered (and stored as n/a) for every field; leave it "
                          "out", i)
    if len(set(choices)) != len(choices):
        raise Refused("a choice is listed twice")
    return choices


class DemographicTable(Table):
    """[[demographics]]: one field asked at registration, a fixed set of choices (no free
    text, nothing that names a person; "prefer not to say" is always offered too)."""

    name: Annotated[Name, AfterValidator(_demographic_name)] = Field(
        description="the participants table's column (BIDS participants.tsv)")
    label: Name = Field(description="what the console shows")
    choices: Annotated[list[str], BeforeValidator(_choices)] = Field(
        description=f"the answers offered (at most {MAX_CHOICES})")

    @model_validator(mode="after")
    def _bids(self):
        if self.name in BIDS_COLUMNS and not set(self.choices) <= set(BIDS_COLUMNS[self.name]):
            raise Refused(f"BIDS's {self.name!r} column takes only "
                          f"{', '.join(BIDS_COLUMNS[self.name])}, got {shown(self.choices)}",
                          "choices")
        return self


def _tables_of(key: str):
    """A [[key]] list: anything else is named as such."""
    def check(value: Any) -> Any:
        if not isinstance(value, list):
            raise Refused(f"expected a list of [[{key}]] tables, got {shown(value)}")
        return value
    return BeforeValidator(check)


class ProtocolFile(Table):
    """A study protocol (TOML): study/protocols/paper.toml is the paper's; see
    docs/reference/protocol.md."""

    unknown_words: ClassVar[str] = "unknown section"

    study: StudyTable
    cost: Cost
    plant: Plant
    tasks: Annotated[dict[str, TaskTable], Field(json_schema_extra={"maxProperties": MAX_TASKS})]
    strategies: Strategies = Field(None, description="per strategy, its options")
    questionnaire: Annotated[list[ItemTable], _tables_of("questionnaire"),
                             _at_most(MAX_ITEMS, "items")] = []
    demographics: Annotated[list[DemographicTable], _tables_of("demographics"),
                            _at_most(MAX_DEMOGRAPHICS, "fields")] = []

    @field_validator("tasks")
    @classmethod
    def _tasks(cls, tasks: dict[str, TaskTable]) -> dict[str, TaskTable]:
        if not tasks:
            raise Refused("a protocol needs at least one task")
        if len(tasks) > MAX_TASKS:
            raise Refused(f"at most {MAX_TASKS} tasks, got {len(tasks)}")
        for name in tasks:
            try:
                _plain(name, MAX_NAME)
            except Refused as exc:
                raise Refused(str(exc), name) from None
            if name.strip() != name or not name or name in RESERVED_TASKS:
                raise Refused(f"a task name must be text without surrounding spaces and not "
                              f"{' or '.join(map(repr, RESERVED_TASKS))} (the over-all-tasks "
                              "rows of the analysis)", name)
        if not any(t.recorded for t in tasks.values()):
            raise Refused("no task is recorded; set recorded = true on at least one")
        return tasks

    @model_validator(mode="after")
    def _unique(self):
        for key, attr, what in (("questionnaire", "id", "item id"),
                                ("demographics", "name", "field")):
            seen = set()
            for i, entry in enumerate(getattr(self, key)):
                value = getattr(entry, attr)
                if value in seen:
                    raise Refused(f"{what} {value!r} is "
                                  f"{'used' if key == 'questionnaire' else 'listed'} twice",
                                  key, i, attr)
                seen.add(value)
        return self


def _context(raw: Any) -> dict:
    """What the file's lengths depend on: its family (the one it names, if known; else the
    default, and the family's own key says what is wrong)."""
    study = raw.get("study") if isinstance(raw, dict) else None
    name = study.get("family", "wrist") if isinstance(study, dict) else "wrist"
    name = name if isinstance(name, str) and name in FAMILIES else "wrist"
    family = FAMILIES[name]()
    return {"family": name, "joints": family.n_joints, "params": family.n_params,
            "rate_index": family.rate_index}


def parse_protocol(raw: dict, source: str) -> Protocol:
    """A Protocol from parsed TOML (or a stored ``to_dict()``); errors name ``source`` and key."""
    context = _context(raw)
    file = config.check(ProtocolFile, raw, source, context)
    st, n = file.study, context["joints"]
    table = file.strategies
    protocol = Protocol(
        name=st.name, strategies=list(st.strategies),
        tasks={name: Task(name=name, theta0=tuple(t.theta0),
                              theta_star=tuple(t.theta_star), recorded=t.recorded,
                              learn=t.learn) for name, t in file.tasks.items()},
        Q=_matrix(file.cost.Q, 2 * n, "Q"), R=_matrix(file.cost.R, n, "R"),
        interaction_threshold=st.interaction_threshold, duration=st.duration, ramp=st.ramp,
        questionnaire=[Item(id=i.id, text=i.text, scale=tuple(i.scale), reverse=i.reverse,
                            anchors=tuple(i.anchors), topic=i.topic)
                       for i in file.questionnaire],
        family=st.family, dt=st.dt, practice_trials=st.practice_trials,
        inertia=tuple(file.plant.inertia),
        damping=tuple(file.plant.damping or [0.0] * n),
        strategy_options={s: (getattr(table, s).options()
                              if table is not None and getattr(table, s) is not None else {})
                          for s in st.strategies},
        demographics=tuple(Demographic(name=d.name, label=d.label, choices=tuple(d.choices))
                           for d in file.demographics),
        source=source,
    )
    try:  # the gains must exist for this Q, R and plant
        protocol.gain()
    except (InputError, np.linalg.LinAlgError, ValueError) as exc:
        raise InputError(f"{source}: cost: no LQR gain for this Q, R and plant "
                         f"({one_line(str(exc), 120)})") from None
    return protocol


def load_protocol(path: str | Path | None = None) -> Protocol:
    """The protocol in a TOML file, or the paper's study when ``path`` is None."""
    file = PAPER if path is None else Path(path)
    return parse_protocol(config.read_toml(file, "protocol"),
                          "paper" if path is None else str(file))


def protocol_from_json(text: str, source: str = "stored protocol") -> Protocol:
    return parse_protocol(json.loads(text), source)


def protocol_schema() -> str:
    """The protocol file's JSON Schema (docs/protocol.schema.json; editors check a protocol
    against it while it is typed)."""
    return config.schema(ProtocolFile, "lqrl-study protocol")
