"""The controller in its own process: trials run at 1 kHz and come out of the ring; e-stop,
lost heartbeat and re-enable work across the process boundary; stop leaves it safe.

Each test runs the loop for about a second. Timing is only reported, never asserted.
"""

import time

import numpy as np
import pytest

from hardware.control import compiled_tick
from hardware.control.samples import RAMP, sample_dtype
from hardware.control.trial import TrialSpec
from hardware.realtime.process import ControllerProcess
from hardware.realtime.status import State
from lqrl.errors import ControllerFault, InputError

GAIN = ((6.25, 0, 0, 0.29, 0, 0), (0, 5.0, 0, 0, 0.25, 0), (0, 0, 5.0, 0, 0, 0.0625))


def _spec(duration=0.6, ramp=0.2):
    return TrialSpec("lqrl", (0.2, 0.2, 0, 0, 0, 0, 1), (0.4, 0.3, 0.1, 0, 0, 0, 1), GAIN,
                     duration=duration, ramp=ramp)


def _wait(proc, pred, timeout=3.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        st = proc.status()
        if pred(st):
            return st
        time.sleep(0.01)
    raise AssertionError(f"timed out; last status {st}")


@pytest.fixture(scope="module")
def shared_proc():
    # a loaded test machine can stall a tick past 10 ms: that trip is tested in
    # test_hw_safety; here the trial's flow is, so the stall threshold is generous
    p = ControllerProcess("twin", participant="realistic", seed=1,
                          safety_options={"stall": 0.2})
    p.start()
    yield p
    p.stop()


@pytest.fixture
def proc(shared_proc):
    """The shared process, out of any safe state a loaded machine's stall may have left."""
    st = shared_proc.status()
    if st.halted:
        shared_proc.heartbeat()
        shared_proc.reenable()
        _wait(shared_proc, lambda s: s.state is State.IDLE)
    return shared_proc


def test_a_trial_runs_and_every_tick_comes_out_of_the_ring(proc):
    proc.drain()
    proc.start_trial(_spec())
    _wait(proc, lambda s: s.trial_running)
    st = _wait(proc, lambda s: s.state is State.DONE)
    s = proc.drain()
    assert s.dtype == sample_dtype(3, 7)
    # 0.6 s at 1 kHz; a loaded machine may skip deadlines (counted), the ring loses nothing
    assert 600 - st.missed <= len(s) <= 600
    assert np.all(np.diff(s["t"]) > 0) and s["t"][0] == 0.0 and s["t"][-1] > 0.59
    assert np.all(s["flags"][s["t"] < 0.2] & RAMP)
    assert st.alive and st.rate_hz > 0 and not st.trial_running
    assert proc.lost == 0
    # the loop's controllers (the trial's, the hold after it) tick compiled unless told not to
    assert st.compiled == (compiled_tick.TICK == "compiled"
                           and not compiled_tick.numba.config.DISABLE_JIT)
    assert 0 < st.busy_p50_us <= st.busy_p99_us
    print(f"\nrealtime: {st.rate_hz:.2f} Hz, p99 {st.late_p99_us:.0f} µs, "
          f"missed {st.missed}, priority {st.priority.label}, a tick's work p50 "
          f"{st.busy_p50_us:.0f} µs")


def test_abort_ends_the_trial_at_once_and_the_robot_returns_to_rest(proc):
    proc.drain()
    proc.start_trial(_spec(duration=10.0, ramp=0.1))
    _wait(proc, lambda s: s.state is State.RUNNING)
    time.sleep(0.4)
    proc.abort_trial()
    st = _wait(proc, lambda s: not s.trial_running)
    assert st.state is State.IDLE
    n = len(proc.drain())
    time.sleep(0.1)
    assert len(proc.drain()) == 0 and n > 300  # no trial samples after the abort
    away = np.abs(proc.status().q).max()
    time.sleep(1.0)
    assert np.abs(proc.status().q).max() < away  # on its way back to rest (0, 0, 0)


def test_estop_then_reenable(proc):
    proc.start_trial(_spec(duration=5.0))
    _wait(proc, lambda s: s.trial_running)
    proc.estop()
    st = _wait(proc, lambda s: s.state is State.SAFE)
    assert "e-stop" in st.fault and not st.trial_running
    with pytest.raises(InputError, match="re-enable"):
        proc.start_trial(_spec())
    proc.reenable()
    st = _wait(proc, lambda s: s.state is State.IDLE)
    assert st.fault is None


def test_lost_heartbeat_trips_the_safe_state():
    with ControllerProcess("twin", participant="none") as proc:  # its own: it arms the check
        for _ in range(5):
            proc.heartbeat()
            time.sleep(0.05)
        assert proc.status().state is not State.SAFE
        st = _wait(proc, lambda s: s.state is State.SAFE)  # no more heartbeats
        assert "heartbeat" in st.fault
        proc.heartbeat()
        proc.reenable()
        _wait(proc, lambda s: s.state is State.IDLE)


def test_bad_specs_fail_in_the_caller(proc):
    with pytest.raises(InputError, match="dt"):
        proc.start_trial(TrialSpec("lqrl", (0.2,) * 7, (0.2,) * 7, GAIN, dt=2e-3))
    with pytest.raises(InputError, match="strategy"):
        proc.start_trial(TrialSpec("nonsense", (0.2,) * 7, (0.2,) * 7, GAIN))


def test_spring_handle_pulls_the_twin_and_stop_leaves_it_disabled():
    with ControllerProcess("twin", participant="spring", end="hold") as p:
        p.set_handle([0.0, 0.4, 0.0])
        st = _wait(p, lambda s: s.q[1] > 0.1)
        p.set_handle(None)
        assert st.alive
    st = p.status()
    assert not st.alive
    with pytest.raises(ControllerFault, match="not running"):
        p.estop()


def test_unknown_options_are_refused():
    with pytest.raises(InputError, match="robot"):
        ControllerProcess("robotron")
    with pytest.raises(InputError, match="person"):
        ControllerProcess("openwrist", participant="spring")


def test_a_start_that_fails_raises_whose_fault_it_is(capfd):
    # a bad option of the robot, refused in the child: the caller's mistake
    with pytest.raises(InputError, match="substeps"):
        ControllerProcess("twin", participant="none", robot_options={"substeps": 0}).start()
    # the child crashed: the controller's fault
    with pytest.raises(ControllerFault, match="controller crashed"):
        ControllerProcess("twin", participant="none", robot_options={"wheels": 4}).start()
    assert "Traceback" in capfd.readouterr().err  # the crash's, from the child, for the lab
    # a start-up that takes longer than it is given: the controller's fault
    p = ControllerProcess("twin", participant="none")
    with pytest.raises(ControllerFault, match="did not start in time"):
        p.start(timeout=0.0)
    assert not p.status().alive
