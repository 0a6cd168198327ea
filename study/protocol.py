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
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hardware.control.samples import sample_dtype
from hardware.control.trial import FAMILIES, TrialSpec
from lqrl.errors import InputError, one_line
from lqrl.learning import LearningRule, TimingRule
from lqrl.lqr import joint_space_model, lqr
from lqrl.strategies import STRATEGIES

PAPER = Path(__file__).with_name("protocols") / "paper.toml"
GAIN_KEYS = {"kp", "kd"}  # [strategies.<name>] kp, kd: a PD gain instead of the LQR gain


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


class _Reader:
    """Pulls typed values out of the parsed TOML, naming file and key in every error."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, what: str):
        if len(what) > MAX_TEXT // 2:  # a value echoed back stays a readable line
            what = what[:MAX_TEXT // 2 - 3] + "..."
        raise InputError(f"{self.source}: key '{one_line(key, MAX_NAME * 2)}': {what}")

    def table(self, data: dict, key: str, allowed: set[str] | None = None,
              required: bool = True) -> dict:
        value = _get(data, key)
        if value is None:
            if required:
                self.fail(key, "missing table")
            return {}
        if not isinstance(value, dict):
            self.fail(key, f"expected a table, got {type(value).__name__}")
        if allowed is not None:
            unknown = sorted(set(value) - allowed)
            if unknown:
                self.fail(f"{key}.{unknown[0]}",
                          f"unknown key; allowed here: {', '.join(sorted(allowed))}")
        return value

    def number(self, data: dict, key: str, default=None, *, positive=False, minimum=None):
        value = _get(data, key, default)
        if value is None:
            self.fail(key, "missing")
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.fail(key, f"expected a number, got {value!r}")
        value = _float(value)
        if not math.isfinite(value):
            self.fail(key, "must be finite")
        if positive and value <= 0:
            self.fail(key, f"must be > 0, got {value}")
        if minimum is not None and value < minimum:
            self.fail(key, f"must be >= {minimum}, got {value}")
        return value

    def integer(self, data, key, default=None, minimum=0):
        value = _get(data, key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"expected a whole number, got {value!r}")
        if value < minimum:
            self.fail(key, f"must be >= {minimum}, got {value}")
        return value

    def boolean(self, data, key, default=None):
        value = _get(data, key, default)
        if not isinstance(value, bool):
            self.fail(key, f"expected true or false, got {value!r}")
        return value

    def string(self, data, key, default=None, limit: int = MAX_NAME):
        value = _get(data, key, default)
        if not isinstance(value, str) or not value.strip():
            self.fail(key, f"expected a non-empty string, got {value!r}")
        return self.text(value, key, limit)

    def text(self, value: str, key: str, limit: int = MAX_NAME) -> str:
        """``value`` if it is plain text a page or a figure can show as it is: printable, no
        HTML markup, at most ``limit`` characters."""
        if not value.isprintable():
            self.fail(key, f"expected plain text on one line, got {value[:40]!r}")
        if _MARKUP.search(value):
            self.fail(key, f"expected plain text, not HTML markup, got {value[:40]!r}")
        if len(value) > limit:
            self.fail(key, f"expected at most {limit} characters, got {len(value)}")
        return value

    def vector(self, data, key, length: int, default=None, *, positive=False, limit=None):
        value = _get(data, key, default)
        if (not isinstance(value, list) or len(value) != length
                or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value)):
            got = (f"{len(value)}" if isinstance(value, list) else repr(value)[:40])
            self.fail(key, f"expected a list of {length} numbers, got {got}")
        arr = np.array([_float(v) for v in value])
        if not np.all(np.isfinite(arr)):
            self.fail(key, "values must be finite")
        if positive and np.any(arr <= 0):
            self.fail(key, f"values must be > 0, got {value}")
        if limit is not None and np.any(np.abs(arr) > limit):
            self.fail(key, f"values must be within ±{limit:g}, got {value}")
        return tuple(float(v) for v in arr)

    def matrix(self, data, key, size: int) -> np.ndarray:
        """A size×size symmetric positive (semi)definite matrix, or its diagonal as a list."""
        value = _get(data, key)
        if isinstance(value, list) and value and all(isinstance(r, list) for r in value):
            try:
                arr = np.asarray(value, dtype=float)
            except (TypeError, ValueError, OverflowError):
                self.fail(key, "rows must be lists of numbers")
            if arr.shape != (size, size):
                self.fail(key, f"expected a {size}x{size} matrix, got shape {arr.shape}")
        else:
            arr = np.diag(self.vector(data, key, size))
        if not np.all(np.isfinite(arr)):
            self.fail(key, "values must be finite")
        if not np.allclose(arr, arr.T):
            self.fail(key, "must be symmetric")
        return arr


_MISSING = object()


def _float(value: int | float) -> float:
    """A TOML number as a float: an integer too large for one becomes inf (refused as such)."""
    try:
        return float(value)
    except OverflowError:
        return math.inf


def _get(data: dict, key: str, default=None):
    value = data.get(key.rsplit(".", 1)[-1], _MISSING)
    return default if value is _MISSING else value


def _strategy_keys(name: str) -> set[str]:
    """The options a strategy takes: its constructor's keywords (LearningRule's for LQR+L)."""
    if name == "lqrl":
        params = inspect.signature(LearningRule).parameters
        return {p for p in params if not p.startswith("_")} | GAIN_KEYS
    params = list(inspect.signature(STRATEGIES[name].__init__).parameters)
    # self, family, theta0, gain; dt comes from the study; kp/kd replace the LQR gain
    return (set(params[4:]) - {"dt"}) | GAIN_KEYS


def _read_strategy_options(r: _Reader, raw: dict, name: str, n_params: int,
                           n_joints: int) -> dict:
    key = f"strategies.{name}"
    opts = dict(r.table(raw, key, allowed=_strategy_keys(name), required=False))
    if ("kp" in opts) != ("kd" in opts):
        r.fail(f"{key}.{'kd' if 'kp' in opts else 'kp'}",
               "give both kp and kd (a PD gain for this strategy), or neither (the LQR gain)")
    out: dict = {}
    for k, v in opts.items():
        sub = f"{key}.{k}"
        if k in GAIN_KEYS:
            vec = r.vector(opts, sub, n_joints)
            if min(vec) < 0:
                r.fail(sub, "gains must be >= 0")
            out[k] = list(vec)
        elif name == "lqrl" and k in ("alpha", "lower", "upper"):
            if isinstance(v, list):
                vec = r.vector(opts, sub, n_params)
                if k == "alpha" and min(vec) < 0:
                    r.fail(sub, "learning rates must be >= 0")
                out[k] = list(vec)
            else:
                out[k] = r.number(opts, sub, minimum=0.0 if k == "alpha" else None)
        elif name == "lqrl" and k == "timing":
            t = r.table(opts, sub, allowed={"step", "bounds"})
            step = r.number(t, f"{sub}.step", TimingRule.step, positive=True)
            bounds = r.vector(t, f"{sub}.bounds", 2, list(TimingRule.bounds), positive=True)
            if bounds[0] >= bounds[1]:
                r.fail(f"{sub}.bounds", f"lower bound must be below the upper, got {bounds}")
            out[k] = {"step": step, "bounds": list(bounds)}
        elif name == "lqrl" and k == "sparse":
            out[k] = r.integer(opts, sub, minimum=1)
            if out[k] > n_params:
                r.fail(sub, f"must be at most the {n_params} parameters of θ, got {out[k]}")
        elif k in POSITIVE_OPTIONS.get(name, ()):
            out[k] = r.number(opts, sub, positive=True)
        else:
            out[k] = r.number(opts, sub, minimum=0.0)
    return out


def _read_demographics(r: _Reader, raw) -> tuple[Demographic, ...]:
    """The ``[[demographics]]`` fields: each a column name, a label and its fixed choices."""
    if not isinstance(raw, list):
        r.fail("demographics", "expected a list of [[demographics]] tables")
    if len(raw) > MAX_DEMOGRAPHICS:
        r.fail("demographics", f"at most {MAX_DEMOGRAPHICS} fields, got {len(raw)}")
    fields: list[Demographic] = []
    for i, d in enumerate(raw):
        key = f"demographics[{i}]"
        if not isinstance(d, dict):
            r.fail(key, "expected a table")
        unknown = sorted(set(d) - {"name", "label", "choices"})
        if unknown:
            r.fail(f"{key}.{unknown[0]}", "unknown key; allowed here: choices, label, name "
                   "(a field has fixed choices: no free text, nothing that names a person)")
        name = r.string(d, f"{key}.name")
        if not DEMOGRAPHIC_NAME.fullmatch(name):
            r.fail(f"{key}.name", f"a column name: lowercase letters, digits and _, starting "
                   f"with a letter, got {name!r}")
        if name in RESERVED_COLUMNS:
            r.fail(f"{key}.name", f"{name!r} is a column of the participants table already")
        if name in BIDS_NUMERIC:
            r.fail(f"{key}.name", f"BIDS's {name!r} column is a number; ask ranges as "
                   f"{name}_range")
        if any(f.name == name for f in fields):
            r.fail(f"{key}.name", f"field {name!r} is listed twice")
        choices = _get(d, "choices")
        if not isinstance(choices, list) or not choices:
            r.fail(f"{key}.choices", f"expected a non-empty list of choices, got {choices!r}")
        if len(choices) > MAX_CHOICES:
            r.fail(f"{key}.choices", f"at most {MAX_CHOICES} choices, got {len(choices)}")
        for c in choices:
            if not isinstance(c, str) or not c.strip() or c != c.strip():
                r.fail(f"{key}.choices", f"a choice is text without surrounding spaces, "
                       f"got {c!r}")
            r.text(c, f"{key}.choices")
            if c.lower() in ("n/a", PREFER_NOT):
                r.fail(f"{key}.choices", f"{c!r} is offered (and stored as n/a) for every "
                       "field; leave it out")
        if len(set(choices)) != len(choices):
            r.fail(f"{key}.choices", "a choice is listed twice")
        if name in BIDS_COLUMNS and not set(choices) <= set(BIDS_COLUMNS[name]):
            r.fail(f"{key}.choices", f"BIDS's {name!r} column takes only "
                   f"{', '.join(BIDS_COLUMNS[name])}, got {choices!r}")
        fields.append(Demographic(name=name, label=r.string(d, f"{key}.label"),
                                  choices=tuple(choices)))
    return tuple(fields)


def parse_protocol(raw: dict, source: str) -> Protocol:
    """A Protocol from parsed TOML (or a stored ``to_dict()``); errors name ``source`` and key."""
    r = _Reader(source)
    if not isinstance(raw, dict):
        raise InputError(f"{source}: expected the tables of a protocol (study, cost, plant, "
                         f"tasks, ...), got {type(raw).__name__}")
    top = set(raw) - {"study", "cost", "plant", "tasks", "strategies", "questionnaire",
                      "demographics"}
    if top:
        r.fail(sorted(top)[0], "unknown section; allowed: study, cost, plant, tasks, "
               "strategies, questionnaire, demographics")
    st = r.table(raw, "study", allowed={"name", "family", "strategies", "duration", "ramp",
                                        "practice_trials", "interaction_threshold", "dt"})
    name = r.string(st, "study.name")
    family_name = r.string(st, "study.family", "wrist")
    if family_name not in FAMILIES:
        r.fail("study.family", f"unknown family {family_name!r}; known: {', '.join(FAMILIES)}")
    family = FAMILIES[family_name]()
    n, m = family.n_joints, family.n_params

    strategies = _get(st, "strategies")
    if (not isinstance(strategies, list) or not strategies
            or not all(isinstance(s, str) for s in strategies)):
        r.fail("study.strategies", f"expected a non-empty list of names, got {strategies!r}")
    for s in strategies:
        if s not in STRATEGIES:
            r.fail("study.strategies", f"unknown strategy {s!r}; known: {', '.join(STRATEGIES)}")
        if not STRATEGIES[s].realtime:
            r.fail("study.strategies", f"{s!r} cannot run in the 1 kHz loop (simulation only); "
                   "use one of: " + ", ".join(k for k, v in STRATEGIES.items() if v.realtime))
    if len(set(strategies)) != len(strategies):
        r.fail("study.strategies", "a strategy is listed twice")
    duration = r.number(st, "study.duration", positive=True)
    ramp = r.number(st, "study.ramp", 0.0, minimum=0.0)
    if ramp >= duration:
        r.fail("study.ramp", f"must be shorter than the trial ({duration} s), got {ramp}")
    dt = r.number(st, "study.dt", LOOP_PERIOD, positive=True)
    if abs(dt - LOOP_PERIOD) > 1e-12:
        r.fail("study.dt", f"must be the controller loop's period, {LOOP_PERIOD} s (1 kHz), "
               f"got {dt}")
    ticks = round(duration / dt)
    need = ticks * 2 * sample_dtype(n, m).itemsize
    if need > MAX_TRIAL_BYTES:
        r.fail("study.duration", f"a trial of {duration:g} s holds {ticks:,} samples, "
               f"{need / 2**30:,.1f} GiB in memory; at most {MAX_TRIAL_BYTES / 2**30:g} GiB "
               f"({MAX_TRIAL_BYTES // (2 * sample_dtype(n, m).itemsize) * dt:,.0f} s)")
    practice = r.integer(st, "study.practice_trials", 1, minimum=0)
    if practice > MAX_PRACTICE:
        r.fail("study.practice_trials", f"at most {MAX_PRACTICE} familiarisation trials per "
               f"condition, got {practice}")
    threshold = r.number(st, "study.interaction_threshold", 0.01, minimum=0.0)

    cost = r.table(raw, "cost", allowed={"Q", "R"})
    Q = r.matrix(cost, "cost.Q", 2 * n)
    R = r.matrix(cost, "cost.R", n)
    if np.any(np.linalg.eigvalsh(Q) < 0):
        r.fail("cost.Q", "must be positive semidefinite")
    if np.any(np.linalg.eigvalsh(R) <= 0):
        r.fail("cost.R", "must be positive definite")
    plant = r.table(raw, "plant", allowed={"inertia", "damping"})
    inertia = r.vector(plant, "plant.inertia", n, positive=True)
    damping = r.vector(plant, "plant.damping", n, [0.0] * n)
    if min(damping) < 0:
        r.fail("plant.damping", "must be >= 0")

    tasks_raw = r.table(raw, "tasks")
    if not tasks_raw:
        r.fail("tasks", "a protocol needs at least one task")
    if len(tasks_raw) > MAX_TASKS:
        r.fail("tasks", f"at most {MAX_TASKS} tasks, got {len(tasks_raw)}")
    tasks = {}
    for tname in tasks_raw:
        key = f"tasks.{tname}"
        r.text(tname, key)
        if tname.strip() != tname or not tname or tname in RESERVED_TASKS:
            r.fail(key, f"a task name must be text without surrounding spaces and not "
                   f"{' or '.join(map(repr, RESERVED_TASKS))} (the over-all-tasks rows of "
                   "the analysis)")
        t = r.table(tasks_raw, key, allowed={"theta0", "theta_star", "recorded", "learn"})
        learn = r.string(t, f"{key}.learn", "both")
        if learn not in LEARN_MODES:
            r.fail(f"{key}.learn", f"expected one of {', '.join(LEARN_MODES)}, got {learn!r}")
        if learn != "both" and family.rate_index is None:
            r.fail(f"{key}.learn", f"family {family_name!r} has no timing parameter; "
                   "use learn = \"both\"")
        tasks[tname] = Task(
            name=tname,
            theta0=r.vector(t, f"{key}.theta0", m, limit=MAX_THETA),
            theta_star=r.vector(t, f"{key}.theta_star", m, limit=MAX_THETA),
            recorded=r.boolean(t, f"{key}.recorded", True),
            learn=learn,
        )
    if not any(t.recorded for t in tasks.values()):
        r.fail("tasks", "no task is recorded; set recorded = true on at least one")

    strat_raw = r.table(raw, "strategies", allowed=set(STRATEGIES), required=False)
    options = {s: _read_strategy_options(r, strat_raw, s, m, n) for s in strategies}
    window = options.get("deform", {}).get("window", 0.0)
    if window > MAX_DEFORM_WINDOW:
        r.fail("strategies.deform.window", f"must be at most {MAX_DEFORM_WINDOW:g} s (Deform "
               f"reshapes the whole window within a 1 ms tick), got {window:g}")

    items_raw = _get(raw, "questionnaire", [])
    if not isinstance(items_raw, list):
        r.fail("questionnaire", "expected a list of [[questionnaire]] tables")
    if len(items_raw) > MAX_ITEMS:
        r.fail("questionnaire", f"at most {MAX_ITEMS} items, got {len(items_raw)}")
    items: list[Item] = []
    for i, it in enumerate(items_raw):
        key = f"questionnaire[{i}]"
        if not isinstance(it, dict):
            r.fail(key, "expected a table")
        unknown = sorted(set(it) - {"id", "text", "scale", "reverse", "anchors", "topic"})
        if unknown:
            r.fail(f"{key}.{unknown[0]}",
                   "unknown key; allowed here: anchors, id, reverse, scale, text, topic")
        iid = r.string(it, f"{key}.id")
        if any(x.id == iid for x in items):
            r.fail(f"{key}.id", f"item id {iid!r} is used twice")
        scale = _get(it, "scale", [1, 7])
        if (not isinstance(scale, list) or len(scale) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in scale)
                or scale[0] >= scale[1]):
            r.fail(f"{key}.scale", f"expected [low, high] whole numbers, got {scale!r}")
        if scale[1] - scale[0] + 1 > MAX_SCALE_POINTS:
            r.fail(f"{key}.scale", f"at most {MAX_SCALE_POINTS} points (one button each), "
                   f"got {scale!r}")
        anchors = _get(it, "anchors", list(Item.anchors))
        if (not isinstance(anchors, list) or len(anchors) != 2
                or not all(isinstance(a, str) for a in anchors)):
            r.fail(f"{key}.anchors", f"expected two labels, got {anchors!r}")
        for a in anchors:
            r.text(a, f"{key}.anchors")
        topic = _get(it, "topic", "")
        if not isinstance(topic, str):
            r.fail(f"{key}.topic", f"expected a string, got {topic!r}")
        r.text(topic, f"{key}.topic")
        items.append(Item(id=iid, text=r.string(it, f"{key}.text", limit=MAX_TEXT),
                          scale=tuple(scale),
                          reverse=r.boolean(it, f"{key}.reverse", False),
                          anchors=tuple(anchors), topic=topic))

    demographics = _read_demographics(r, _get(raw, "demographics", []))

    protocol = Protocol(
        name=name, strategies=list(strategies), tasks=tasks, Q=Q, R=R,
        interaction_threshold=threshold, duration=duration, ramp=ramp, questionnaire=items,
        family=family_name, dt=dt, practice_trials=practice, inertia=inertia, damping=damping,
        strategy_options=options, demographics=demographics, source=source,
    )
    try:  # the gains must exist for this Q, R and plant
        protocol.gain()
    except (InputError, np.linalg.LinAlgError, ValueError) as exc:
        r.fail("cost", f"no LQR gain for this Q, R and plant ({exc})")
    return protocol


def load_protocol(path: str | Path | None = None) -> Protocol:
    """The protocol in a TOML file, or the paper's study when ``path`` is None."""
    file = PAPER if path is None else Path(path)
    source = "paper" if path is None else str(file)
    try:
        text = file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{file}: protocol file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{file}: cannot read the protocol file ({exc})") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{file}: not valid TOML ({exc})") from None
    except RecursionError:
        raise InputError(f"{file}: not valid TOML (nested too deeply)") from None
    return parse_protocol(raw, source)


def protocol_from_json(text: str, source: str = "stored protocol") -> Protocol:
    return parse_protocol(json.loads(text), source)
