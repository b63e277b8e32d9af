"""Geometry of the straight track that the circular track model stands for (§7.1).

The train runs ``laps`` times round a circle of ``n_bays`` sleepers; unwrapped, that is a
straight track of ``(laps + 1) n_bays`` sleepers, in the track frame: along the direction of
travel, origin at the middle of the straight section, straight sleeper ``i`` standing for
circle sleeper ``i mod n_bays``. The train centre (middle of the axle span) runs from
``-laps C / 2`` to ``+laps C / 2`` (``C`` the circumference). Both functions here depend on
the track's geometry and the laps alone, so the ground side can lay out its load points
before the track model runs (:meth:`railvib_ros.track.result.TrackResult.unwrap` returns the
same positions).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["straight_sleeper_x", "laps_for"]


def straight_sleeper_x(track, laps):
    """Return the sleeper positions of the unwrapped straight track, m, centred on 0.

    Copy ``k`` of circle sleeper ``c`` sits at ``k C + x_c`` (``x_c`` its position on the
    circle, :attr:`TrackParams.sleeper_positions`), and the whole row is shifted so that its
    first and last sleepers are symmetric about 0: ``(i - (n - 1) / 2) spacing`` for a
    uniform spacing.

    Parameters
    ----------
    track : TrackParams
    laps : int
        Laps of the run (a float is rounded to the nearest integer).

    Returns
    -------
    ((laps + 1) n_bays,) m

    Examples
    --------
    >>> from railvib_ros.track import TrackParams, straight_sleeper_x
    >>> straight_sleeper_x(TrackParams(n_bays=4, sleeper_spacing=0.5), laps=1)
    array([-1.75, -1.25, -0.75, -0.25,  0.25,  0.75,  1.25,  1.75])
    """
    n_copies = int(round(laps)) + 1
    raw = (np.arange(n_copies)[:, None] * track.circumference
           + track.sleeper_positions[None, :]).ravel()
    return raw - 0.5 * (raw[0] + raw[-1])


def laps_for(vehicle, track):
    """Smallest number of laps whose straight track has one circumference passed by every axle.

    A straight sleeper at ``X`` is passed by every axle within the record iff
    ``|X| <= (laps C - span) / 2`` (the leading axle reaches it after the start, the last axle
    leaves it before the end; see :meth:`railvib_ros.track.result.TrackResult.unwrap`). That
    section is at least one circumference (``n_bays`` sleepers) long iff
    ``laps >= 1 + span / C``: 2 for the paper's vehicle (which uses 4) and for ``emu8`` on
    its sized circle (329 bays).

    Parameters
    ----------
    vehicle : VehicleParams
    track : TrackParams

    Returns
    -------
    int

    Examples
    --------
    >>> from railvib_ros.track import TrackParams, VehicleParams, laps_for
    >>> laps_for(VehicleParams.passenger(), TrackParams())   # 9.6 m span, 36 m circle
    2
    """
    return int(math.ceil(1.0 + vehicle.span / track.circumference - 1e-12))
