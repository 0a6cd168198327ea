"""The shared-memory ring: order, no torn or stale rows, loss counted when the reader lags."""

import numpy as np

from hardware.realtime.ring import Ring


def test_rows_come_out_in_order_once():
    ring = Ring.create(4, 16)
    try:
        for k in range(10):
            ring.push(np.full(4, float(k)))
        out = ring.drain()
        np.testing.assert_array_equal(out[:, 0], np.arange(10))
        assert ring.drain().shape == (0, 4)
        ring.push(np.full(4, 10.0))
        np.testing.assert_array_equal(ring.drain()[:, 0], [10.0])
    finally:
        ring.close()


def test_a_slow_reader_loses_the_oldest_and_knows_it():
    ring = Ring.create(2, 8)
    try:
        for k in range(20):
            ring.push(np.array([k, -k], dtype=float))
        out = ring.drain()
        np.testing.assert_array_equal(out[:, 0], np.arange(12, 20))
        assert ring.lost == 12
        np.testing.assert_array_equal(ring.latest(3)[:, 0], [17, 18, 19])
    finally:
        ring.close()


def test_a_reader_in_another_attachment_sees_the_writer():
    ring = Ring.create(3, 32)
    reader = Ring.attach(ring.name, 3, 32)
    try:
        ring.push(np.array([1.0, 2.0, 3.0]))
        np.testing.assert_array_equal(reader.drain(), [[1.0, 2.0, 3.0]])
    finally:
        reader.close()
        ring.close()
