# Copyright 2026 pneumatic_servo maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
A shared-memory ring of fixed-size records: one writer that never waits, one reader.

The real-time process writes one record per period (`write`: a few struct packs into shared
memory, no lock, no system call); the host reads them in order (`read`). A reader that falls
more than `capacity` records behind loses the oldest: they are overwritten, never waited for,
and counted in `dropped` (the writer does not know or care). Each slot carries its record's
sequence number before and after the body (a sequence lock): the writer marks the slot busy
(-1), writes the body, then the number; a reader that sees anything but the number it expects
on both sides was overtaken while copying and counts the record as dropped. The head (records
written) is stored after the slot, the reader's tail for the writer's status. As with
`hardware.sim.SimCard`, this relies on the stores of one process reaching another in program
order (x86-64, and CPython writes each pack whole): an emulation-grade guarantee, sufficient
for records that are only ever observed, never acted on.
"""

from __future__ import annotations

import multiprocessing
import struct
from typing import Any, Iterator, Optional

_SEQ = struct.Struct('<q')
#: Header: head (records written), tail (records the reader has passed).
_HEADER = struct.Struct('<qq')


class Ring:
    """A ring of `capacity` records of layout `body` over a shared buffer."""

    def __init__(self, body: struct.Struct, capacity: int, buffer: Optional[Any] = None,
                 ctx: Any = None):
        """Make a ring; `buffer` given: attach to another process's (from `buffer`)."""
        if capacity < 1:
            raise ValueError(f'ring capacity = {capacity} must be >= 1')
        self.body = body
        self.capacity = int(capacity)
        self._slot = _SEQ.size + body.size
        size = _HEADER.size + self.capacity * self._slot
        if buffer is None:
            buffer = (ctx or multiprocessing).RawArray('b', size)
        self.buffer = buffer
        self._view = memoryview(buffer).cast('B')
        if len(self._view) != size:
            raise ValueError(f'ring buffer of {len(self._view)} bytes; {size} expected')
        self._head = 0          # the writer's own count (it is the only writer)
        #: The reader's next record, and what it lost (overwritten before it was read).
        self.tail = 0
        self.dropped = 0

    @property
    def head(self) -> int:
        """Return the number of records written so far."""
        return _HEADER.unpack_from(self._view, 0)[0]

    @property
    def backlog(self) -> int:
        """Return the records written that the reader has not passed yet (the writer's view)."""
        head, tail = _HEADER.unpack_from(self._view, 0)
        return head - tail

    def write(self, values: tuple) -> None:
        """Write one record (the writer's thread); overwrites the oldest when full."""
        n = self._head
        off = _HEADER.size + (n % self.capacity) * self._slot
        view = self._view
        _SEQ.pack_into(view, off, -1)
        self.body.pack_into(view, off + _SEQ.size, *values)
        _SEQ.pack_into(view, off, n)
        self._head = n + 1
        _SEQ.pack_into(view, 0, n + 1)

    def read(self, limit: Optional[int] = None) -> Iterator[tuple]:
        """Yield the records not read yet, oldest first (up to `limit`), counting losses."""
        view, body, seq = self._view, self.body, _SEQ
        head = self.head
        tail = self.tail
        if head - tail > self.capacity:        # overtaken: the oldest are gone
            self.dropped += head - self.capacity - tail
            tail = head - self.capacity
        end = head if limit is None else min(head, tail + limit)
        while tail < end:
            off = _HEADER.size + (tail % self.capacity) * self._slot
            before = seq.unpack_from(view, off)[0]
            values = body.unpack_from(view, off + seq.size)
            after = seq.unpack_from(view, off)[0]
            tail += 1
            if before == after == tail - 1:
                yield values
            else:
                self.dropped += 1
            self.tail = tail
            _SEQ.pack_into(view, _SEQ.size, tail)
        self.tail = tail
        _SEQ.pack_into(view, _SEQ.size, tail)
