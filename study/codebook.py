"""The codebook: what every exported column means, its unit and, for a categorical one, its
levels — the one definition behind ``export``'s CSV and Parquet (``codebook.json``), the BIDS
sidecars (``export --bids``), the LSL samples stream's channels (``serve --lsl``) and the labels
of the console's review plots.

A sample (one 1 kHz tick, ``hardware.control.samples.sample_dtype``) holds the time, the state
x = [q; q̇] and the torques u_h (the participant's, estimated) and u_r (the robot's) of Eq. 1,
the trajectory ξ(θ) and the correct one ξ(θ*) (Eq. 4) as positions then velocities per joint,
the parameters θ (the wrist family's a … g, §4.3) and the flags. ``sample_channels`` names each
vector entry; ``SAMPLE_FLAGS`` the flag columns a table splits the bitmask into.

``codebook(protocol, ...)`` is the whole book for a protocol (its strategies, tasks and items
are the levels; its ``[[demographics]]`` are columns of the participants table), keyed by
table then column, each entry in BIDS's sidecar vocabulary (``Description``, ``Units``,
``Levels``) so the same entries go into the BIDS sidecars.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hardware.control.samples import CEDED, INTERACTING, LATE, RAMP, SAFE, SATURATED, STALLED

WRIST_JOINTS = ("PS", "FE", "RU")
WRIST_PARAMS = ("a", "b", "c", "d", "e", "f", "g")
JOINT_NAMES = {"PS": "pronation/supination", "FE": "flexion/extension",
               "RU": "radial/ulnar deviation"}
#: units of the wrist family's θ = (a, b, c, d, e, f, g): angles, and the frequency g of cos(g t)
WRIST_THETA_UNITS = ("rad",) * 6 + ("rad/s",)
STRATEGY_NAMES = {"lqrl": "LQR+L: LQR that learns the trajectory from the person's torque "
                          "(Eq. 9-11)",
                  "share": "Share: shared control that cedes the robot while the person pushes",
                  "deform": "Deform: the trajectory deformed locally by the person's push",
                  "replan": "Replan: the trajectory replanned from the person's push"}
#: the robots a trial runs on (``trials.robot``; the BIDS ``tracksys`` entity)
ROBOT_NAMES = {"openwrist": "the OpenWrist (Pezent et al. 2017), a 3-DoF wrist exoskeleton",
               "twin": "the OpenWrist's simulated twin (hardware.robots.twin: its dynamics, "
                       "motors, encoders and current sense)",
               "linear": "the protocol's linearised plant (a simulation with a perfect torque "
                         "sensor)"}


@dataclass(frozen=True)
class Column:
    """One column (or channel): ``unit`` None for text, counts and identifiers; ``levels``
    (value -> meaning) for a categorical one. A sample channel also names the sample ``field``
    and ``index`` it comes from, its ``kind`` (the LSL channel type) and the Motion-BIDS
    channel ``bids_type`` and ``tracked_point``."""

    name: str
    description: str
    unit: str | None = None
    levels: dict[str, str] | None = None
    field: str = ""
    index: int = -1
    kind: str = ""
    bids_type: str = "MISC"
    tracked_point: str = "n/a"

    def entry(self) -> dict:
        """The sidecar entry: Description, Units (when it has one), Levels (when categorical)."""
        out: dict = {"Description": self.description}
        if self.unit is not None:
            out["Units"] = self.unit
        if self.levels:
            out["Levels"] = dict(self.levels)
        return out


BOOL_LEVELS = {"0": "no", "1": "yes"}
#: the flag bits a samples table gives a 0/1 column each (name, bit, meaning)
SAMPLE_FLAGS = (
    ("interacting", INTERACTING, "the participant's torque ‖u_h‖ was above the protocol's "
                                 "interaction threshold"),
    ("ceded", CEDED, "the strategy had ceded the robot to the person (Share with its gains off "
                     "after a measured push); counted as interaction time"),
    ("ramp", RAMP, "the start-up ramp: gains rising, no learning, no interaction"),
    ("safe", SAFE, "the safety supervisor held the robot in its safe state (e-stop, fault)"),
    ("saturated", SATURATED, "a torque was clamped by the safety supervisor"),
)
#: every bit of the stored (and LSL-streamed) flags bitmask
FLAG_BITS = {"interacting": INTERACTING, "ramp": RAMP, "safe": SAFE, "saturated": SATURATED,
             "late": LATE, "stalled": STALLED, "ceded": CEDED}

_FIELDS = {  # field -> (unit, kind, BIDS type, what), for the per-joint entries
    "q": ("rad", "position", "JNTANG", "joint angle q (measured)"),
    "qd": ("rad/s", "velocity", "VEL", "joint velocity q̇ (measured)"),
    "u_h": ("N·m", "torque", "MISC", "the participant's torque u_h, estimated from the motors' "
                                     "current sense (Eq. 1)"),
    "u_r": ("N·m", "torque", "MISC", "the robot's torque u_r beyond gravity compensation (Eq. 1)"),
}
_TRAJ = {"xi": "the robot's trajectory ξ(θ) at this time (Eq. 4)",
         "xi_star": "the correct trajectory ξ(θ*) at this time (Eq. 4)"}


def family_names(n_joints: int, n_params: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The joints' and parameters' names of a family of that size: the wrist's (PS, FE, RU;
    a … g), else their indices."""
    joints = WRIST_JOINTS if n_joints == 3 else tuple(str(i) for i in range(n_joints))
    params = WRIST_PARAMS if n_params == 7 else tuple(str(i) for i in range(n_params))
    return joints, params


def protocol_names(protocol) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``family_names`` of a protocol's trajectory family."""
    from hardware.control.trial import build_family

    family = build_family(protocol.trial_spec(protocol.strategies[0], next(iter(protocol.tasks))))
    return family_names(family.n_joints, family.n_params)


def _joint(j: str) -> str:
    return f"{j} ({JOINT_NAMES[j]})" if j in JOINT_NAMES else f"joint {j}"


def sample_channels(joints=WRIST_JOINTS, params=WRIST_PARAMS,
                    theta_units=WRIST_THETA_UNITS) -> list[Column]:
    """Each vector entry of a sample, in the order of export's columns and of the LSL samples
    stream: q, q̇, u_h, u_r per joint; ξ(θ) and ξ(θ*) as q then q̇ per joint; θ per parameter."""
    n = len(joints)
    out = []
    for name in ("q", "qd", "u_h", "u_r"):
        unit, kind, bids, what = _FIELDS[name]
        out += [Column(f"{name}_{j}", f"{what}, {_joint(j)}", unit, field=name, index=k,
                       kind=kind, bids_type=bids, tracked_point=j) for k, j in enumerate(joints)]
    for name in ("xi", "xi_star"):
        for part, offset in (("q", 0), ("qd", n)):
            unit, kind, _, what = _FIELDS[part]
            out += [Column(f"{name}_{part}_{j}", f"{_TRAJ[name]}: {what.split(' (')[0]}, "
                           f"{_joint(j)}", unit, field=name, index=offset + k, kind=kind,
                           tracked_point=j) for k, j in enumerate(joints)]
    units = theta_units if len(theta_units) == len(params) else (None,) * len(params)
    out += [Column(f"theta_{p}", f"the trajectory's parameter θ_{p} (the family's θ, §4.3; "
                   "learned by LQR+L, Eq. 9-11)", units[i], field="theta", index=i,
                   kind="parameter") for i, p in enumerate(params)]
    return out


def sample_columns(joints=WRIST_JOINTS, params=WRIST_PARAMS) -> list[tuple[str, str, int]]:
    """(label, field, index) of each of ``sample_channels``."""
    return [(c.name, c.field, c.index) for c in sample_channels(joints, params)]


TIME = Column("t", "trial time since the trial's first tick", "s", kind="time",
              bids_type="LATENCY")
LATE_US = Column("late_us", "how late the tick started after its due time (the 1 kHz loop's "
                 "lateness)", "µs")


def samples_table(joints=WRIST_JOINTS, params=WRIST_PARAMS,
                  theta_units=WRIST_THETA_UNITS) -> list[Column]:
    """The columns of a samples table (export's samples files, BIDS motion files), in order:
    t, ``sample_channels``, one 0/1 column per ``SAMPLE_FLAGS``, late_us."""
    flags = [Column(name, f"1 when {what}", None, dict(BOOL_LEVELS)) for name, _, what in
             SAMPLE_FLAGS]
    return [TIME, *sample_channels(joints, params, theta_units), *flags, LATE_US]


def lsl_channels(joints=WRIST_JOINTS, params=WRIST_PARAMS,
                 theta_units=WRIST_THETA_UNITS) -> list[tuple[str, str, str]]:
    """(label, unit, type) of every channel of the LSL samples stream: t, ``sample_channels``
    and the flags bitmask (``FLAG_BITS``)."""
    chans = [TIME, *sample_channels(joints, params, theta_units)]
    return [(c.name, c.unit or "", c.kind) for c in chans] + [("flags", "bitmask", "flags")]


def plot_label(name: str, joints=WRIST_JOINTS, params=WRIST_PARAMS) -> str:
    """A plot's legend for a sample column: its name and unit, e.g. "u_h_PS (N·m)" (a name the
    table does not have, as it is)."""
    col = {c.name: c for c in samples_table(joints, params)}.get(name)
    return f"{col.name} ({col.unit})" if col is not None and col.unit else name


# --- the tables -----------------------------------------------------------------------------
TRIAL_KINDS = {"practice": "familiarisation: not analysed", "recorded": "recorded: analysed"}
TRIAL_STATUS = {"complete": "ran its whole duration",
                "aborted": "stopped early (experimenter, e-stop, fault, crash); kept, and the "
                           "step redone",
                "incomplete": "still running when the study file was read"}
EVENT_KINDS = {
    "registered": "participant registered", "resumed": "session resumed after a restart",
    "break_end": "a break between blocks ended", "interaction_start": "‖u_h‖ rose above the "
    "interaction threshold", "interaction_end": "‖u_h‖ fell below it",
    "safe_state": "the robot entered its safe state", "safe_state_end": "it left it",
    "stalls": "the loop stalled (> 10 ms) during the trial", "abort": "the trial was aborted "
    "(reason in detail)", "fault": "a fault of the robot or controller", "crash": "the trial was "
    "cut off by a crash (marked on the next start)", "estop": "the e-stop was pressed",
    "controller_restart": "the controller was restarted",
}


def _c(name, description, unit=None, levels=None) -> Column:
    return Column(name, description, unit, levels)


def _shared(protocol) -> dict[str, Column]:
    strategies = {s: STRATEGY_NAMES.get(s, s) for s in protocol.strategies}
    tasks = {n: ("recorded task" if t.recorded else "familiarisation task") + f" {n}: θ0 "
             f"{list(t.theta0)} → θ* {list(t.theta_star)}" for n, t in protocol.tasks.items()}
    items = {it.id: it.text for it in protocol.questionnaire}
    cols = [
        _c("participant", "the participant's pseudonymous code"),
        _c("participant_number", "the participant's number (keys the counterbalanced plan)"),
        _c("number", "the participant's number (keys the counterbalanced plan)"),
        _c("participant_id", "the participant's row in the study file"),
        _c("trial_id", "the trial's id in the study file (names its samples)"),
        _c("session_id", "the session's id in the study file"),
        _c("strategy", "the robot's strategy", levels=strategies),
        _c("task", "the task (θ0 → θ*)", levels=tasks),
        _c("kind", "familiarisation or recorded trial", levels=TRIAL_KINDS),
        _c("attempt", "attempt number of this step (from 1; an aborted attempt is redone)"),
        _c("status", "how the attempt ended", levels=TRIAL_STATUS),
        _c("started_at", "when the trial started (UTC, ISO 8601)"),
        _c("ended_at", "when the trial ended (UTC, ISO 8601)"),
        _c("synthetic", "True for a simulated participant (simulate study)",
           levels={"True": "simulated", "False": "a person"}),
        _c("seed", "the simulated participant's seed (empty for a person)"),
        _c("created_at", "when the participant was registered (UTC, ISO 8601)"),
        _c("rate_hz", "the loop's measured tick rate during the trial", "Hz"),
        _c("late_p50_us", "median lateness of the ticks", "µs"),
        _c("late_p99_us", "99th percentile of the ticks' lateness", "µs"),
        _c("late_max_us", "largest lateness of a tick", "µs"),
        _c("missed", "ticks that missed their deadline"),
        _c("n_samples", "samples (1 kHz ticks) stored"),
        _c("step", "the step of the participant's plan (from 0)"),
        _c("robot", "the robot the trial ran on (empty: not recorded, a study file of schema 1)",
           levels=dict(ROBOT_NAMES)),
        _c("block", "the strategy block of the plan (from 0)"),
        _c("samples_file", "the trial's samples file, relative to this folder"),
        _c("item", "the questionnaire item (Table 1)", levels=items),
        _c("reverse", "True for a reverse-worded item (scored 8 − value)",
           levels={"True": "reverse-keyed", "False": "as worded"}),
        _c("value", "the answer on the item's scale (1-7: strongly disagree … strongly agree)"),
        _c("answered_at", "when the questionnaire was submitted (UTC, ISO 8601)"),
        _c("topic", "what the item pair measures"),
        _c("t", "trial time of the event (empty for one outside a trial)", "s"),
        _c("detail", "the event's detail in words"),
        _c("wall", "when the event was stored (UTC, ISO 8601)"),
        _c("cost", "the trial's total cost J: the trapezoidal integral over the whole trial "
           "of ‖x − ξ(θ*)‖²_Q + ‖u_r‖²_R (Eq. 2 with the loss of Eq. 3; the protocol's Q, R)"),
        _c("interaction_time", "time with the participant's torque ‖u_h‖ above the "
           "interaction threshold, or the robot ceded to them (Share)", "s"),
        _c("smoothness", "SPARC, the spectral arc length of the joint-space speed ‖q̇‖ "
           "(Balasubramanian et al. 2015; closer to 0 is smoother)"),
        _c("final_parameter_error", "‖θ − θ*‖ at the trial's last sample"),
    ]
    book = {c.name: c for c in cols}
    book["kind@events"] = _c("kind", "what happened", levels=dict(EVENT_KINDS))
    return book


#: the columns of each tidy table, in order (export's CSV and Parquet; store.py's read API)
_ATTEMPTS = ["trial_id", "participant", "strategy", "task", "kind", "attempt", "status",
             "started_at", "ended_at", "synthetic", "rate_hz", "late_p99_us", "missed",
             "late_p50_us", "late_max_us", "n_samples", "step", "block", "session_id",
             "participant_number", "robot"]
TABLES = {
    "trials": [*_ATTEMPTS, "samples_file"],
    "attempts": _ATTEMPTS,
    "answers": ["participant", "strategy", "item", "reverse", "value", "answered_at",
                "synthetic", "session_id", "topic"],
    #: then the protocol's demographic fields (``demographic_columns``)
    "participants": ["participant", "number", "synthetic", "seed", "created_at",
                     "participant_id"],
    "events": ["t", "kind@events", "detail", "trial_id", "participant", "wall"],
    #: the per-trial measures (analysis.metrics.MEASURES) of BIDS's derivative dataset
    "measures": ["participant", "strategy", "task", "attempt", "trial_id", "cost",
                 "interaction_time", "smoothness", "final_parameter_error"],
}


@dataclass
class Codebook:
    """The codebook of one protocol: ``tables[name]`` is that table's columns in order."""

    tables: dict[str, list[Column]] = field(default_factory=dict)

    def to_json(self) -> dict:
        return {name: {c.name: c.entry() for c in cols} for name, cols in self.tables.items()}

    def column(self, table: str, name: str) -> Column:
        return next(c for c in self.tables[table] if c.name == name)


def demographic_columns(protocol) -> list[Column]:
    """The participants table's column for each of the protocol's ``[[demographics]]``: its
    label, and its choices as the levels; missing for "prefer not to say" or not asked."""
    return [Column(d.name, f"{d.label} (asked at registration; empty/n/a: prefer not to say, "
                   "or not asked, as of a simulated participant)",
                   levels={c: c for c in d.choices}) for d in protocol.demographics]


def codebook(protocol, joints=WRIST_JOINTS, params=WRIST_PARAMS,
             theta_units=WRIST_THETA_UNITS) -> Codebook:
    """Every exported table's columns with their meaning, unit and levels, for ``protocol``."""
    shared = _shared(protocol)
    tables = {name: [shared[c] for c in cols] for name, cols in TABLES.items()}
    tables["participants"] += demographic_columns(protocol)
    tables["samples"] = samples_table(joints, params, theta_units)
    return Codebook(tables)
