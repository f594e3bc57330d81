"""Channel names of ``AxleBoxAcceleration`` records, in data order.

One sensor per wheelset gives ``wheelset_<i>/<vertical|lateral>``; one sensor per axle box gives
``wheelset_<i>/<left|right>/<vertical|lateral>``, left before right and vertical before lateral.
Wheelsets count from 1 in passage order. The simulator, the dataset factory and the degree
models build and check names with these functions, so the layouts cannot drift apart.
"""
from __future__ import annotations

import numbers
from collections.abc import Sequence

__all__ = ['DIRECTIONS', 'SIDES', 'wheelset_channels', 'side_channels', 'stream_channels']

#: The measured directions of an axle-box accelerometer, in data order.
DIRECTIONS: tuple[str, str] = ('vertical', 'lateral')
#: The sides of a wheelset, in data order.
SIDES: tuple[str, str] = ('left', 'right')


def _count(n_wheelsets: int) -> int:
    if isinstance(n_wheelsets, bool) or not isinstance(n_wheelsets, numbers.Integral) or n_wheelsets < 1:
        raise ValueError(f'n_wheelsets: must be an integer >= 1, got {n_wheelsets!r}')
    return int(n_wheelsets)


def wheelset_channels(n_wheelsets: int, quantities: Sequence[str] = DIRECTIONS) -> tuple[str, ...]:
    """``wheelset_<i>/<quantity>`` for each wheelset, then each quantity.

    >>> wheelset_channels(2)
    ('wheelset_1/vertical', 'wheelset_1/lateral', 'wheelset_2/vertical', 'wheelset_2/lateral')
    """
    return tuple(f'wheelset_{w}/{q}' for w in range(1, _count(n_wheelsets) + 1) for q in quantities)


def side_channels(n_wheelsets: int, quantities: Sequence[str] = DIRECTIONS) -> tuple[str, ...]:
    """``wheelset_<i>/<left|right>/<quantity>`` for each wheelset, then each side, then each quantity.

    >>> side_channels(1, ('vertical',))
    ('wheelset_1/left/vertical', 'wheelset_1/right/vertical')
    """
    return tuple(f'wheelset_{w}/{side}/{q}' for w in range(1, _count(n_wheelsets) + 1)
                 for side in SIDES for q in quantities)


def stream_channels(n_wheelsets: int, axle_box_sides: bool = False) -> tuple[str, ...]:
    """The acceleration stream's channels: one sensor per wheelset, or one per axle box."""
    return side_channels(n_wheelsets) if axle_box_sides else wheelset_channels(n_wheelsets)
