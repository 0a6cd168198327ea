"""A fake ``quanser.hardware`` for tests: the documented HIL calls, recorded, on a toy plant.

Every call is appended to ``HIL.calls`` of its card as (name, args...) with array arguments
copied. The plant: three joints whose encoder counts move at ``COUNTS_PER_VOLT`` counts/s per
volt of command (reached with a ``LAG`` s lag) while the amplifier is enabled, stopped at
hard stops ``stops`` (counts); the plant advances 1 ms at every ``write_analog``. The current
sense reads back the commanded current. ``faults`` are the fault lines; ``expire()`` makes
the watchdog expire.
"""

import numpy as np

COUNTS_PER_VOLT = 20000.0
DT = 1e-3
LAG = 0.02

instances = []


class HILError(Exception):
    def __init__(self, message="HIL error"):
        super().__init__(message)
        self.message = message

    def get_error_message(self):
        return self.message


class DigitalState:
    LOW = 0
    HIGH = 1
    TRISTATE = 2


class HIL:
    fail_open = False

    def __init__(self, card_type=None, card_identifier="0"):
        if HIL.fail_open:
            raise HILError("no Q8-USB found")
        self.calls = [("open", card_type, card_identifier)]
        self.counts = np.zeros(3)
        self.velocity = np.zeros(3)
        self.volts = np.zeros(3)
        self.enabled = np.zeros(3, dtype=bool)
        self.faults = np.zeros(3, dtype=np.int8)
        self.stops = np.array([[-5000.0, 5000.0], [-4000.0, 4300.0], [-4200.0, 3200.0]])
        self.expired = False
        self.watchdog = None
        self.time = 0.0
        self.closed = False
        self.fail = set()  # names of calls that raise HILError
        instances.append(self)

    def _rec(self, name, *args):
        if self.closed:
            raise HILError(f"{name} on a closed card")
        self.calls.append((name, *[np.array(a, copy=True) if isinstance(a, np.ndarray) else a
                                   for a in args]))
        if name in self.fail:
            raise HILError(f"{name} failed (injected)")

    def now(self):
        return self.time

    # -- configuration
    def set_digital_directions(self, inputs, n_in, outputs, n_out):
        self._rec("set_digital_directions", inputs, n_in, outputs, n_out)

    def set_encoder_counts(self, channels, n, buffer):
        self._rec("set_encoder_counts", channels, n, buffer)
        self.counts[np.asarray(channels)] = np.asarray(buffer)

    def set_card_specific_options(self, options, size):
        self._rec("set_card_specific_options", options, size)

    # -- immediate I/O
    def read_encoder(self, channels, n, buffer):
        self._rec("read_encoder", channels, n)
        buffer[:] = np.round(self.counts[np.asarray(channels)]).astype(np.int32)

    def read_other(self, channels, n, buffer):
        self._rec("read_other", channels, n)
        buffer[:] = self.velocity[np.asarray(channels) - 14000]

    def read_analog(self, channels, n, buffer):
        self._rec("read_analog", channels, n)
        buffer[:] = np.where(self.enabled, self.volts, 0.0)[np.asarray(channels)]

    def read_digital(self, channels, n, buffer):
        self._rec("read_digital", channels, n)
        buffer[:] = self.faults[np.asarray(channels)]

    def write_analog(self, channels, n, buffer):
        self._rec("write_analog", channels, n, buffer)
        if self.expired:
            raise HILError("watchdog expired: outputs are locked until cleared")
        self.volts[np.asarray(channels)] = np.asarray(buffer)
        self._step()

    def write_digital(self, channels, n, buffer):
        self._rec("write_digital", channels, n, buffer)
        if self.expired and np.any(buffer):
            raise HILError("watchdog expired: outputs are locked until cleared")
        self.enabled[np.asarray(channels)] = np.asarray(buffer) != 0

    def _step(self):
        # speed follows the command with a 20 ms lag (the joint's inertia), stops are rigid
        goal = np.where(self.enabled, self.volts * COUNTS_PER_VOLT, 0.0)
        self._speed = getattr(self, "_speed", np.zeros(3))
        self._speed += (goal - self._speed) * (DT / LAG)
        new = np.clip(self.counts + self._speed * DT, self.stops[:, 0], self.stops[:, 1])
        self._speed[new != self.counts + self._speed * DT] = 0.0
        self.velocity = (new - self.counts) / DT
        self.counts = new
        self.time += DT

    # -- watchdog
    def watchdog_set_analog_expiration_state(self, channels, n, buffer):
        self._rec("watchdog_set_analog_expiration_state", channels, n, buffer)

    def watchdog_set_digital_expiration_state(self, channels, n, buffer):
        self._rec("watchdog_set_digital_expiration_state", channels, n, buffer)

    def watchdog_start(self, timeout):
        self._rec("watchdog_start", timeout)
        self.watchdog = timeout

    def watchdog_reload(self):
        self._rec("watchdog_reload")
        return not self.expired

    def watchdog_is_expired(self):
        self._rec("watchdog_is_expired")
        return self.expired

    def watchdog_clear(self):
        self._rec("watchdog_clear")
        self.expired = False

    def watchdog_stop(self):
        self._rec("watchdog_stop")
        self.watchdog = None

    def expire(self):
        """The watchdog ran out: 0 V out, enables low (as the card does)."""
        self.expired = True
        self.volts[:] = 0.0
        self.enabled[:] = False

    def close(self):
        self._rec("close")
        self.closed = True

    def names(self):
        return [c[0] for c in self.calls]
