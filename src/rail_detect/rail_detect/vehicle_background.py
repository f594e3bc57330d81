"""Which wheelsets read their own vehicle rather than the track in the support windows (no rclpy).

Every wheelset of a vehicle runs over the same track, so a support defect (loose fasteners, a CA
void) shows in every wheelset's window of the same grid cell. A fault on the vehicle shows in one
wheelset, or one bogie, at every cell instead. A flat wheel is the known case: the wheel-flat
rule judges the flat wheelset and its windows count as normal (:mod:`rail_detect.detector`), but
the impacts also reach its bogie partner through the bogie frame. On CRH2 with a 0.3 mm flat on
wheelset 3, wheelset 4 read CA mortar disengagement in 76 of 93 support windows of a 500 m run
(2 of 93 without the flat) and, with two marginal votes of the other bogie, raised a false CA
report.

:class:`VehicleBackground` keeps each wheelset's classifier-2 votes per cell. A wheelset has a
*background* class ``c`` when, over its last ``cells`` decided cells (every wheelset voted),
it voted ``c`` in at least ``fraction`` of them while most of the other wheelsets (those not
judged flat) voted normal there. Its votes for ``c`` then say nothing about the track and count
as normal; a vote for another defect class still counts (the partner above read the real loose
fasteners as fasteners). Only cells before the one being judged are used, so a defect never
explains itself away, and a defect seen by every wheelset never builds a background.
"""
from __future__ import annotations

import bisect
from typing import Collection

__all__ = ['VehicleBackground']


class VehicleBackground:
    """Per-wheelset vote history of the support cells and the background class it implies.

    Parameters
    ----------
    n_wheelsets : int
        Wheelsets of the vehicle; a cell is decided when all of them have voted (with one, the
        background is off: there are no others to compare).
    cells : int
        Decided cells of history per judgement (0 turns the background off).
    fraction : float
        Share of those cells a class must hold, against the others' normal, in (0, 1].
    normal_label : str
        Classifier 2's name of the healthy class.
    """

    def __init__(self, n_wheelsets: int, cells: int = 20, fraction: float = 0.6,
                 normal_label: str = 'normal') -> None:
        if n_wheelsets < 1:
            raise ValueError(f'n_wheelsets: must be >= 1, got {n_wheelsets}')
        if cells < 0:
            raise ValueError(f'cells: must be >= 0 (0 = off), got {cells}')
        if not 0 < fraction <= 1:
            raise ValueError(f'fraction: must be in (0, 1], got {fraction}')
        self.n_wheelsets = int(n_wheelsets)
        self.cells = int(cells) if n_wheelsets >= 2 else 0  # one wheelset has no others to compare
        self.fraction = float(fraction)
        self.normal_label = normal_label
        self._votes: dict[int, dict[int, str]] = {}  # cell key -> wheelset -> voted class
        self._decided: list[int] = []                 # keys of decided cells, ascending
        #: Latest judgement per wheelset (1-based): its background class, or None.
        self.latest: dict[int, str | None] = {}

    def record(self, key: int, wheelset: int, label: str) -> None:
        """One window's vote: classifier 2's class for ``wheelset`` in support cell ``key``."""
        if self.cells == 0:
            return
        cell = self._votes.setdefault(int(key), {})
        if int(wheelset) in cell:
            return  # a repeated window (replayed block)
        cell[int(wheelset)] = str(label)
        if len(cell) == self.n_wheelsets:
            bisect.insort(self._decided, int(key))  # cells may complete out of order
            self._forget()

    def _forget(self) -> None:
        # keep enough decided cells for a judgement of any cell still to come
        keep = 4 * self.cells + 16
        if len(self._decided) > keep:
            old = self._decided[:-keep]
            self._decided = self._decided[-keep:]
            for k in old:
                self._votes.pop(k, None)
            first = self._decided[0]
            for k in [k for k in self._votes if k < first]:
                del self._votes[k]

    def background(self, wheelset: int, before_key: int, flat: Collection[int] = ()) -> str | None:
        """The class ``wheelset`` reads from its vehicle before cell ``before_key``, or None.

        ``flat``: wheelsets judged flat, left out of "the other wheelsets" (their windows read
        the flat). None while fewer than ``cells`` decided cells lie before ``before_key``.
        """
        w = int(wheelset)
        if self.cells == 0:
            return None
        end = bisect.bisect_left(self._decided, before_key)
        history = self._decided[max(0, end - self.cells):end]
        if len(history) < self.cells:
            self.latest[w] = None
            return None
        counts: dict[str, int] = {}
        for k in history:
            cell = self._votes[k]
            mine = cell.get(w)
            if mine is None or mine == self.normal_label:
                continue
            others = [lab for ws, lab in cell.items() if ws != w and ws not in flat]
            if others and sum(lab == self.normal_label for lab in others) > len(others) / 2:
                counts[mine] = counts.get(mine, 0) + 1
        best = max(counts, key=counts.get, default=None)
        out = best if best is not None and counts[best] >= self.fraction * self.cells else None
        self.latest[w] = out
        return out
