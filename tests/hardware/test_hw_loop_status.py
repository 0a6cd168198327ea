"""The status block the loop and its parent share: a named layout whose every number is one
aligned 8-byte store (the other process never reads half of one), written through per-field
views and read back by name; the parent's typed record of it (``ControllerStatus``) and the
words its states print as."""

import json

import numpy as np

from hardware.realtime.loop import _kind
from hardware.realtime.status import (
    FAULT_BYTES,
    STATUS,
    ControllerStatus,
    FaultKind,
    Life,
    State,
    Status,
)
from lqrl.errors import ControllerFault, Fault, InputError, RobotFault


def test_every_number_is_an_aligned_float64():
    for name in STATUS.names:
        dtype, offset = STATUS.fields[name][:2]
        if name == "fault":
            assert dtype.base == np.uint8 and dtype.shape == (FAULT_BYTES,)
            continue
        assert dtype.base == np.float64 and offset % 8 == 0, name


def test_views_write_the_shared_record_and_the_fault_text_round_trips():
    buf = bytearray(b"\xff" * STATUS.itemsize)
    writer, reader = Status(buf, create=True), Status(buf)  # two views of one block
    snap = reader.snapshot()
    assert snap["ticks"] == 0 and reader.fault() is None and not snap["q"].any()
    writer.f.ticks[0] = 12
    writer.f.state[0] = State.SAFE
    writer.f.life[0] = Life.TICKING
    writer.f.q[:] = [0.1, -0.2, 0.3]
    snap = reader.snapshot()
    assert snap["ticks"] == 12 and State(int(snap["state"])) is State.SAFE
    assert Life(int(snap["life"])) is Life.TICKING
    np.testing.assert_array_equal(snap["q"], [0.1, -0.2, 0.3])
    writer.set_fault("joint 2 beyond its soft limit (31.0°)")
    assert reader.fault() == "joint 2 beyond its soft limit (31.0°)"
    assert reader.snapshot()["fault_seq"] == 1
    writer.set_fault("x" * 2000)  # cut to fit, NUL-terminated
    assert reader.fault() == "x" * (FAULT_BYTES - 1)
    writer.set_fault(None)
    assert reader.fault() is None and reader.snapshot()["fault_seq"] == 3
    writer.set_fault("Q8-USB: opening the card failed", FaultKind.ROBOT)  # whose it is, too
    assert FaultKind(int(reader.snapshot()["fault_kind"])) is FaultKind.ROBOT


def test_a_state_prints_as_its_word_in_messages_and_stored_events():
    assert [str(s) for s in State] == ["idle", "ramp", "running", "done", "safe", "fault"]
    assert f"the robot is in its {State.SAFE} state" == "the robot is in its safe state"
    assert f"[{State.DONE:>6}]" == "[  done]"
    assert json.dumps({"state": State.RUNNING.label}) == '{"state": "running"}'


def test_the_status_record_says_halted_moving_and_the_timing_it_measured():
    assert ControllerStatus(state=State.SAFE).halted and ControllerStatus(state=State.FAULT).halted
    assert not ControllerStatus(state=State.DONE).halted
    assert ControllerStatus(state=State.RAMP).moving and not ControllerStatus().moving
    unpaced = ControllerStatus(state=State.DONE)  # the in-process runner measures no timing
    assert unpaced.timing() == {}
    paced = ControllerStatus(rate_hz=999.8, late_p50_us=4.0, late_p99_us=21.0, late_max_us=80.0,
                             missed=2)
    assert paced.timing() == {"rate_hz": 999.8, "late_p50_us": 4.0, "late_p99_us": 21.0,
                              "late_max_us": 80.0, "missed": 2}


def test_the_child_says_whose_its_fault_is():
    assert _kind(InputError("twin substeps must be >= 1, got 0")) is FaultKind.INPUT
    assert _kind(RobotFault("amplifier fault on joint(s) [1]")) is FaultKind.ROBOT
    assert _kind(ControllerFault("x")) is _kind(Fault("x")) is FaultKind.CONTROLLER
    assert _kind(ZeroDivisionError()) is FaultKind.CONTROLLER  # a crash
