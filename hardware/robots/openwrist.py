"""The OpenWrist on a Quanser Q8-USB, through Quanser's HIL Python API (``quanser.hardware``).

The SDK is imported only when this robot is built; without it the error says what is needed
and where it comes from. Wiring (docs/design.md §4), one channel per joint j = 0 PS, 1 FE, 2 RU:

    encoder j              → q_j     = sign_j · counts · 2π/2000 · η_j + offset_j      (rad)
    other 14000 + j        → q̇_j     = sign_j · counts/s · 2π/2000 · η_j               (rad/s)
    analog out j           ← i_j     = sign_j · τ_j · η_j / kt_j, limited to the peak current,
                                        at the amplifier's 1 A/V                       (V)
    digital out j          ← amplifier enable (active high)
    digital in j           → amplifier fault (active high unless ``fault_active_low``)
    analog in j            → current sense i_j (``sense_gain`` A/V) → τ_m = kt·i/η   (N·m)

Safety: the card's watchdog (100 ms) is armed on ``open`` with 0 V on the analog outputs and
the enables low on expiry, and reloaded by every ``write`` (every tick); on enable the
commands are zeroed before the enables go high, on disable the commands go to zero and the
enables low. ``close`` always disables the amplifiers, whatever failed before. A raised fault
line moves the robot to the FAULT state and disables it within the read that sees it.

The reading's ``tau_h`` is the raw signal of the authors' estimate: the motors' torque from
current sense minus the gravity compensation; ``make_estimator`` gives the estimator
(``hardware.control.estimator``) that turns it into u_h. ``gravity`` is −τ_g(q) of the wrist's
rigid-body model (``hardware.robots.wrist_model``, the one the twin integrates); its centres of
mass are
assumptions: identify your device's and pass them as ``model=`` (a ``WristModel`` or the path
of its TOML file) before relying on the compensation.
"""

from __future__ import annotations

import importlib
import math
import time

import numpy as np

from hardware._compiled import gravity_torque
from hardware.robots import owparams as ow
from hardware.robots.robot import Reading, Robot, RobotState
from hardware.robots.wrist_model import WristModel
from lqrl.errors import InputError, RobotFault

SDK_HELP = (
    "the OpenWrist needs the Quanser SDK's Python API (quanser.hardware), which is not on "
    "PyPI: install the Quanser SDK (https://github.com/quanser/quanser_sdk_linux, or the "
    "installer from quanser.com on Windows) and its Python packages, or use --robot twin"
)

CHANNELS = (0, 1, 2)
VELOCITY_BASE = 14000  # the Q8-USB's hardware velocity "other" channels: 14000 + encoder
AMP_GAIN = 1.0  # A per V of command


def import_hil():
    """``quanser.hardware`` or an InputError that says where the SDK comes from (serve's exit
    code 2: ``--robot openwrist`` on a machine without it; the fix is the person's: install it,
    or choose the twin)."""
    try:
        return importlib.import_module("quanser.hardware")
    except ImportError:
        raise InputError(SDK_HELP) from None


class OpenWrist(Robot):
    """The real robot. ``open()`` connects and arms the watchdog; ``calibrate()`` finds the
    encoder zeros at the hard stops; ``enable()`` powers the amplifiers."""

    safe_action = "disable"

    def __init__(self, card_type: str = "q8_usb", card_id: str = "0", *,
                 dt: float = 1e-3, watchdog: float = 0.1, signs=(1, 1, 1),
                 offsets=None, sense_gain: float = 1.0, fault_active_low: bool = False,
                 model: WristModel | str | None = None):
        self.model = WristModel.of(model)
        self._model_p = self.model.params()
        self.hil = import_hil()
        self.n_joints = 3
        self.limits = ow.LIMITS
        self.state = RobotState.DISABLED
        self.card_type, self.card_id = card_type, str(card_id)
        self.dt = float(dt)
        if not 0 < watchdog <= 1.0:
            raise InputError(f"watchdog timeout must be in (0, 1] s, got {watchdog}")
        self.watchdog = float(watchdog)
        self.sign = np.asarray(signs, dtype=float)
        self.offset = np.zeros(3) if offsets is None else np.asarray(offsets, dtype=float)
        self.sense_gain = float(sense_gain)
        self.fault_active_low = bool(fault_active_low)
        self.calibrated = offsets is not None
        self.card = None
        self.fault: str | None = None
        self._ch = np.array(CHANNELS, dtype=np.uint32)
        self._vel_ch = np.array([VELOCITY_BASE + c for c in CHANNELS], dtype=np.uint32)
        self._counts = np.zeros(3, dtype=np.int32)
        self._other = np.zeros(3, dtype=np.float64)
        self._analog_in = np.zeros(3, dtype=np.float64)
        self._digital_in = np.zeros(3, dtype=np.int8)
        self._volts = np.zeros(3, dtype=np.float64)
        self._t0 = time.monotonic()

    # -- connection ------------------------------------------------------------------------
    def _call(self, what: str, fn, *args):
        try:
            return fn(*args)
        except self.hil.HILError as exc:
            raise RobotFault(f"Q8-USB: {what} failed: {exc.get_error_message()}") from None

    def open(self) -> None:
        """Connect to the card, put every output in its safe value, arm the watchdog."""
        if self.card is not None:
            return
        self.card = self._call("opening the card", self.hil.HIL, self.card_type, self.card_id)
        try:
            ch, n = self._ch, len(CHANNELS)
            self._call("setting digital directions", self.card.set_digital_directions,
                       ch, n, ch, n)
            self._outputs_off()
            low = getattr(getattr(self.hil, "DigitalState", None), "LOW", 0)
            self._call("setting the watchdog's analog state",
                       self.card.watchdog_set_analog_expiration_state, ch, n, np.zeros(n))
            self._call("setting the watchdog's digital state",
                       self.card.watchdog_set_digital_expiration_state, ch, n,
                       np.full(n, int(low), dtype=np.int32))
            if self._call("checking the watchdog", self.card.watchdog_is_expired):
                self._call("clearing the watchdog", self.card.watchdog_clear)
            self._call("starting the watchdog", self.card.watchdog_start, self.watchdog)
        except BaseException:
            self.close()
            raise

    def _outputs_off(self) -> None:
        ch, n = self._ch, len(CHANNELS)
        self._volts[:] = 0.0
        self.card.write_analog(ch, n, self._volts)
        self.card.write_digital(ch, n, np.zeros(n, dtype=np.int8))

    def close(self) -> None:
        """Amplifiers off, watchdog stopped, card closed — whatever state it was in."""
        if self.card is None:
            self.state = RobotState.DISABLED
            return
        card, self.card = self.card, None
        errors = []
        for step in (lambda: self._disable_card(card), card.watchdog_stop, card.close):
            try:
                step()
            except Exception as exc:  # keep going: the amplifiers must end up off
                errors.append(exc)
        self.state = RobotState.DISABLED
        if errors and not isinstance(errors[0], self.hil.HILError):
            raise errors[0]

    # -- the Robot interface ---------------------------------------------------------------
    def enable(self) -> None:
        """Zero the commands, check the fault lines, then raise the enables."""
        if self.card is None:
            raise InputError("the OpenWrist is not open: call open() first")
        if not self.calibrated:
            raise InputError("the OpenWrist is not calibrated: run calibrate() first")
        ch, n = self._ch, len(CHANNELS)
        if self._call("checking the watchdog", self.card.watchdog_is_expired):
            # it expired (a stalled loop, a slow start): clear it and arm it again
            self._call("clearing the watchdog", self.card.watchdog_clear)
            self._call("starting the watchdog", self.card.watchdog_start, self.watchdog)
        self._volts[:] = 0.0
        self._call("zeroing the commands", self.card.write_analog, ch, n, self._volts)
        faulted = self._faulted()
        if faulted:
            self.state = RobotState.FAULT
            raise RobotFault(f"amplifier fault on joint(s) {faulted}: clear it, then re-enable")
        self._call("enabling the amplifiers", self.card.write_digital, ch, n,
                   np.ones(n, dtype=np.int8))
        self.fault = None
        self.state = RobotState.ENABLED

    def _disable_card(self, card) -> None:
        ch, n = self._ch, len(CHANNELS)
        self._volts[:] = 0.0
        try:
            card.write_analog(ch, n, self._volts)
        finally:
            card.write_digital(ch, n, np.zeros(n, dtype=np.int8))

    def disable(self) -> None:
        """Commands to 0 V, enables low. Safe at any time, more than once."""
        if self.card is not None:
            try:
                self._disable_card(self.card)
            except self.hil.HILError:
                pass  # nothing more to do from here: the watchdog cuts the amplifiers
        if self.state is not RobotState.FAULT:
            self.state = RobotState.DISABLED

    def _faulted(self) -> list[int]:
        self._call("reading the fault lines", self.card.read_digital, self._ch,
                   len(CHANNELS), self._digital_in)
        active = self._digital_in == (0 if self.fault_active_low else 1)
        return [int(j) for j in np.flatnonzero(active)]

    def read(self) -> Reading:
        card, ch, n = self.card, self._ch, len(CHANNELS)
        if card is None:
            raise InputError("the OpenWrist is not open: call open() first")
        self._call("reading the encoders", card.read_encoder, ch, n, self._counts)
        self._call("reading the velocities", card.read_other, self._vel_ch, n, self._other)
        self._call("reading the current sense", card.read_analog, ch, n, self._analog_in)
        if self.state is RobotState.ENABLED:
            faulted = self._faulted()
            if faulted:
                self.disable()
                self.state = RobotState.FAULT
                self.fault = f"amplifier fault on joint(s) {faulted}"
        res = ow.RAD_PER_COUNT
        q = self.sign * self._counts * res + self.offset
        qd = self.sign * self._other * res
        amps = self.sign * self._analog_in * self.sense_gain
        tau_m = amps * ow.TORQUE_PER_AMP
        return Reading(time.monotonic() - self._t0, q, qd, tau_m - self.gravity(q))

    def torque_to_volts(self, tau) -> np.ndarray:
        """Joint torque (N·m) → amplifier command (V): i = τ·η/kt, limited to the peak current."""
        amps = np.clip(np.asarray(tau, dtype=float) / ow.TORQUE_PER_AMP, -ow.I_PEAK, ow.I_PEAK)
        return self.sign * amps / AMP_GAIN

    def write(self, tau) -> None:
        """Command the torques (zero unless enabled) and reload the watchdog."""
        card = self.card
        if card is None:
            raise InputError("the OpenWrist is not open: call open() first")
        if self.state is RobotState.ENABLED and np.all(np.isfinite(tau)):
            self._volts[:] = self.torque_to_volts(tau)
        else:
            self._volts[:] = 0.0
        self._call("writing the commands", card.write_analog, self._ch, len(CHANNELS),
                   self._volts)
        if not self._call("reloading the watchdog", card.watchdog_reload):
            self.disable()
            self.state = RobotState.FAULT
            self.fault = "the Q8-USB watchdog expired (a tick came too late)"

    def gravity(self, q) -> np.ndarray:
        """−τ_g(q) of ``model``: the torque that holds the wrist still at q (N·m)."""
        return -np.array(gravity_torque(self._model_p, float(q[0]), float(q[1]), float(q[2])))

    def make_estimator(self):
        from hardware.control.estimator import HumanTorqueEstimator

        return HumanTorqueEstimator(dt=self.dt)

    # -- calibration -----------------------------------------------------------------------
    def calibrate(self, *, speed: float = 0.25, max_torque=(0.8, 0.8, 0.6),
                  kd: float = 0.6, settle: float = 0.2, timeout: float = 30.0,
                  clock=time.monotonic, sleep=time.sleep) -> np.ndarray:
        """Find each joint's encoder zero at its hard stops and return the offsets (rad).

        Joint by joint (RU, FE, PS), the others held where they are: drive towards the lower
        stop at ``speed`` rad/s with at most ``max_torque`` N·m until it has not moved for
        ``settle`` s, then the upper stop; the stops are the joint limits, so the offset maps
        the lower stop to ``q_min``, and the span between the stops must match the limits
        within 5°. The robot then returns to 0 and is left enabled, holding there.
        Any failure disables the amplifiers.
        """
        if self.card is None:
            self.open()
        self.calibrated = True  # enable() needs it; reset below if this fails
        self.offset = np.zeros(3)
        lows, highs = np.zeros(3), np.zeros(3)
        try:
            self.enable()
            hold = self.read().q
            for j in (2, 1, 0):
                lows[j] = self._drive_to_stop(j, -1, hold, speed, max_torque, kd, settle,
                                              timeout, clock, sleep)
                highs[j] = self._drive_to_stop(j, +1, hold, speed, max_torque, kd, settle,
                                               timeout, clock, sleep)
                span = highs[j] - lows[j]
                expected = ow.Q_MAX[j] - ow.Q_MIN[j]
                if abs(span - expected) > math.radians(5.0):
                    raise RobotFault(
                        f"calibration of joint {j}: the stops are {math.degrees(span):.1f}° "
                        f"apart, expected {math.degrees(expected):.1f}°: check the encoder "
                        f"wiring and the signs")
                hold[j] = 0.5 * (lows[j] + highs[j])  # park between the stops meanwhile
            self.offset = ow.Q_MIN - lows
            self._move_to(np.zeros(3), max_torque, kd, 2.0, clock, sleep)
            return self.offset.copy()
        except BaseException:
            self.calibrated = False
            self.disable()
            raise

    def _pd(self, target, qd_target, r, max_torque, kd, kp=8.0):
        tau = kp * (target - r.q) + kd * (qd_target - r.qd) + self.gravity(r.q)
        return np.clip(tau, -np.asarray(max_torque), np.asarray(max_torque))

    def _drive_to_stop(self, j, direction, hold, speed, max_torque, kd, settle, timeout,
                       clock, sleep):
        start = clock()
        r = self.read()
        target = hold.copy()
        target[j] = r.q[j]
        still_since, last_q = None, r.q[j]
        while True:
            now = clock()
            if now - start > timeout:
                raise RobotFault(f"calibration of joint {j}: no hard stop within {timeout} s")
            r = self.read()
            if self.state is not RobotState.ENABLED:
                raise RobotFault(f"calibration stopped: {self.fault or 'robot disabled'}")
            target[j] += direction * speed * self.dt
            qd_target = np.zeros(3)
            qd_target[j] = direction * speed
            self.write(self._pd(target, qd_target, r, max_torque, kd))
            if abs(r.q[j] - last_q) > 4 * ow.RAD_PER_COUNT[j]:
                still_since, last_q = None, r.q[j]
            elif still_since is None:
                still_since = now
            elif now - still_since >= settle and abs(target[j] - r.q[j]) > 0.05:
                return float(r.q[j])
            sleep(self.dt)

    def _move_to(self, goal, max_torque, kd, duration, clock, sleep):
        r = self.read()
        start_q, t0 = r.q.copy(), clock()
        while True:
            s = min(1.0, (clock() - t0) / duration)
            target = start_q + (goal - start_q) * (s**3 * (10 - 15 * s + 6 * s * s))
            r = self.read()
            self.write(self._pd(target, np.zeros(3), r, max_torque, kd))
            if s >= 1.0:
                return
            sleep(self.dt)
