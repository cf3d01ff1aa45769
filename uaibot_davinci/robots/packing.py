"""Constant tables packed for the compiled kernels: a few buffers instead of dozens of arrays.

numba handles every array argument of a call on its own (type check, unboxing): about 60 ns
each, several microseconds for the 50-80 arrays a step's kernels read. :class:`Packed` lays
named arrays end to end in one 1-D buffer per dtype (float64, int64, int32, bool) and
records, per name, its offset and shape in an int64 ``layout`` table (S, 5): offset in its
buffer, then up to four dimensions (1 for the ones it lacks). A kernel entry takes the
buffers and the layout and takes its views back out (``robots.kernels.tables``: ``f1`` ..
``f4`` by the slot's number), which costs nothing per element.

The arrays the Python side reads and writes between calls (an engine's pool, warm starts,
row gains; a cart's configurations) are views of the buffers (:meth:`Packed.view`), so that
a write from Python is what the next call reads.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["Packed", "DTYPES", "views_of"]

#: The buffers' dtypes, in the order :attr:`Packed.buffers` holds them.
DTYPES = (np.dtype(np.float64), np.dtype(np.int64), np.dtype(np.int32), np.dtype(np.bool_))


class Packed:
    """Named arrays laid end to end in one buffer per dtype.

    Args:
        slots: the names, in the order of the kernels' slot numbers (a name's row in
            :attr:`layout`).
        arrays: name -> array (up to 4 dimensions, a dtype of :data:`DTYPES`); every slot
            must be given. Values are copied in.

    Attributes:
        buffers: (float64, int64, int32, bool) 1-D buffers (each at least one element).
        layout: (S, 5) int64: per slot its offset in its dtype's buffer and its shape.
    """

    def __init__(self, slots: Sequence[str], arrays: Mapping[str, Any]) -> None:
        self.slots = tuple(slots)
        missing = [s for s in self.slots if s not in arrays]
        if missing:
            raise ValueError(f"arrays must give every slot; missing {missing}")
        self.layout = np.ones((len(self.slots), 5), dtype=np.int64)
        sizes = [0] * len(DTYPES)
        where: list[tuple[int, int]] = []
        for s, name in enumerate(self.slots):
            a = np.asarray(arrays[name])
            if a.dtype not in DTYPES or a.ndim > 4:
                raise ValueError(f"{name}: a table must have a dtype of {DTYPES} and at most 4 "
                                 f"dimensions, got {a.dtype} and {a.ndim}")
            b = DTYPES.index(a.dtype)
            self.layout[s, 0] = sizes[b]
            self.layout[s, 1:1 + a.ndim] = a.shape
            where.append((b, sizes[b]))
            sizes[b] += a.size
        self.buffers = tuple(np.zeros(max(n, 1), dtype=t) for n, t in zip(sizes, DTYPES))
        self._views: dict[str, np.ndarray] = {}
        for s, name in enumerate(self.slots):
            a = np.asarray(arrays[name])
            b, off = where[s]
            v = self.buffers[b][off:off + a.size].reshape(a.shape)
            v[...] = a
            self._views[name] = v

    def view(self, name: str) -> np.ndarray:
        """The buffer's view of ``name`` (its shape; writes go to the buffer)."""
        return self._views[name]

    def sub_layout(self, slots: Sequence[str], rows: Mapping[str, tuple[int, int]]) -> np.ndarray:
        """A layout (len(slots), 5) for views of this buffer's rows: slot i is the
        ``rows[slots[i]] = (first, count)`` rows (along the first axis) of this table's
        array of that name (a block of it that another kernel entry reads as its own)."""
        out = np.ones((len(slots), 5), dtype=np.int64)
        for i, name in enumerate(slots):
            s = self.slots.index(name)
            first, count = rows[name]
            shape = self._views[name].shape
            row = int(np.prod(shape[1:], dtype=np.int64))
            out[i, 0] = self.layout[s, 0] + first * row
            out[i, 1] = count
            out[i, 2:1 + len(shape)] = shape[1:]
        return out


def views_of(buffers: Sequence[np.ndarray], layout: np.ndarray,
             like: Sequence[np.ndarray]) -> list[np.ndarray]:
    """The views that ``layout`` (one row per array, as :attr:`Packed.layout`) gives in
    ``buffers`` (one per dtype of :data:`DTYPES`) of arrays shaped and typed as ``like``
    (ValueError when a row does not give that shape or leaves its buffer)."""
    layout = np.asarray(layout)
    if layout.ndim != 2 or layout.shape != (len(like), 5):
        raise ValueError(f"layout must have shape ({len(like)}, 5), got {layout.shape}")
    out = []
    for i, a in enumerate(like):
        buf = buffers[DTYPES.index(a.dtype)]
        if buf.dtype != a.dtype or buf.ndim != 1:
            raise ValueError(f"buffers[{DTYPES.index(a.dtype)}] must be a 1-D {a.dtype} array")
        off = int(layout[i, 0])
        shape = tuple(int(v) for v in layout[i, 1:1 + a.ndim])
        if shape != a.shape or off < 0 or off + a.size > buf.size:
            raise ValueError(f"layout row {i} must give shape {a.shape} inside its buffer, "
                             f"got {shape} at {off}")
        out.append(buf[off:off + a.size].reshape(a.shape))
    return out
