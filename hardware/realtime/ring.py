"""A shared-memory ring of fixed-size float64 rows: one writer (the 1 kHz loop), one reader.

The writer never waits: it stores a row in slot ``count % capacity`` and then bumps ``count``
(one aligned 8-byte store, the last thing it does). The reader copies the rows between its own
position and ``count`` and then re-reads ``count``: any row the writer may have overwritten
meanwhile (more than ``capacity`` behind) is dropped and counted in ``lost`` — a torn row is
never returned. Rows are ``hardware.control.samples`` sample rows (``from_rows`` turns them into
records) or anything else of fixed width.
"""

from __future__ import annotations

from multiprocessing import shared_memory

import numpy as np

_HEADER = 8  # float64 slots before the rows: [0] count (as float64, exact below 2**53)


class Ring:
    """Create with ``Ring.create(width, capacity)`` (owner) or ``Ring.attach(name, ...)``."""

    def __init__(self, shm: shared_memory.SharedMemory, width: int, capacity: int, owner: bool):
        self.shm = shm
        self.width = int(width)
        self.capacity = int(capacity)
        self.owner = owner
        buf = np.ndarray((_HEADER + self.width * self.capacity,), dtype=np.float64,
                         buffer=shm.buf)
        self._header = buf[:_HEADER]
        self._rows = buf[_HEADER:].reshape(self.capacity, self.width)
        self._read = int(self._header[0])  # the reader's position
        self.lost = 0

    @classmethod
    def create(cls, width: int, capacity: int, name: str | None = None) -> Ring:
        """A new ring (its shared memory named ``name``, or by the OS)."""
        size = 8 * (_HEADER + int(width) * int(capacity))
        shm = shared_memory.SharedMemory(name=name, create=True, size=size)
        ring = cls(shm, width, capacity, owner=True)
        ring._header[:] = 0.0
        ring._read = 0
        return ring

    @classmethod
    def attach(cls, name: str, width: int, capacity: int) -> Ring:
        return cls(shared_memory.SharedMemory(name=name), width, capacity, owner=False)

    @property
    def name(self) -> str:
        return self.shm.name

    @property
    def count(self) -> int:
        """Rows ever written."""
        return int(self._header[0])

    # -- the writer ------------------------------------------------------------------------
    def push(self, row: np.ndarray) -> None:
        k = int(self._header[0])
        self._rows[k % self.capacity] = row
        self._header[0] = k + 1

    # -- the reader ------------------------------------------------------------------------
    def drain(self) -> np.ndarray:
        """The rows written since the last drain, oldest first, shape (k, width)."""
        end = int(self._header[0])
        start = max(self._read, end - self.capacity)
        self.lost += start - self._read
        if end <= start:
            self._read = end
            return np.empty((0, self.width))
        idx = np.arange(start, end) % self.capacity
        out = self._rows[idx].copy()
        after = int(self._header[0])  # overwritten while we copied?
        first_valid = after - self.capacity
        if first_valid > start:
            drop = first_valid - start
            self.lost += drop
            out = out[drop:]
        self._read = end
        return out

    def latest(self, k: int) -> np.ndarray:
        """A copy of the newest ≤ k rows, oldest first, without moving the reader."""
        end = int(self._header[0])
        start = max(0, end - min(int(k), self.capacity))
        out = self._rows[np.arange(start, end) % self.capacity].copy()
        first_valid = int(self._header[0]) - self.capacity
        return out[max(0, first_valid - start):]

    def skip(self) -> None:
        """Forget what is waiting (the reader starts from now)."""
        self._read = int(self._header[0])

    def close(self) -> None:
        self._header = self._rows = None
        self.shm.close()
        if self.owner:
            try:
                self.shm.unlink()
            except FileNotFoundError:
                pass  # already removed
