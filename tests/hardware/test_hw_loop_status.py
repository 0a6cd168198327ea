"""The status block the loop and its parent share: a named layout whose every number is one
aligned 8-byte store (the other process never reads half of one), written through per-field
views and read back by name."""

import numpy as np

from hardware.realtime.status import FAULT_BYTES, STATUS, Life, State, Status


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
