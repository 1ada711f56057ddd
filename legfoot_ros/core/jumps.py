"""The jump rule: a marker that moves further between two consecutive frames than a walking leg
can is not a measurement of one movement but a seam (a recording or an emulator looped back to its
start, two trials put end to end, a stream switched to another subject or volume); the estimates
restart there as after a gap.

Bound per frame: ``jump_bound_m(rate_hz) = max(MAX_MARKER_SPEED_M_S / rate_hz, MIN_JUMP_M)``.

* ``MAX_MARKER_SPEED_M_S`` (15 m/s): no marker on a walking leg moves that fast. The fastest, the
  toe in swing, peaks at about 2.5-3 times the walking speed (4-7 m/s from slow to fast walking;
  a running foot about 10 m/s). On the shared trials (every protocol marker of both legs, as
  the leg processor gets them) the fastest step is 4.8 m/s (chiba a04, 3.2 cm in one 150 Hz
  frame) and the longest 5.7 cm (OpenSim subject01, 3.4 m/s at 60 Hz): 4.4 times below the
  bound at least (``test/test_core_jumps.py`` checks each trial).
* ``MIN_JUMP_M`` (0.15 m), the floor: at high frame rates the speed bound alone would fall to a
  few centimetres, which a label swap of a medial/lateral pair (5-12 cm apart on the protocol,
  the rigid-segment rule's fault, ``guards``) or a reconstruction flicker can cross in one frame;
  a step is a jump only beyond the widest such pair on a leg. At 100 Hz and above the floor
  decides (0.15 m); at 50 Hz the speed (0.30 m).

A loop seam of a walking trial is a step of the walkway's length (about 4.3 m for the synthetic
walk looped by ``legfoot qtm emulate --loop`` and ``replay --loop-for``): far beyond either.

Where it applies: every streaming stage (``core.leg.FilterStage``: the leg processor of the
dynamics node, ``legfoot process``, the filter node) and the whole-trial stage
(``LegProcessor.run_trial``, which filters each part between seams on its own). A step is only
measured between consecutive frames where the marker is known in both (a marker coming back
after an occlusion is the gap rule's); the frames a restart of another kind already begins (a
step in the frame times) are not counted twice.
"""

from __future__ import annotations

from typing import Final

import numpy as np
from numpy.typing import NDArray

from legfoot_ros.core.kernels.compiled import kernel

from .errors import LegfootError

Array = NDArray[np.float64]

MAX_MARKER_SPEED_M_S: Final[float] = 15.0
"""No marker on a walking (or running) leg moves faster, m/s (the module docstring says why)."""
MIN_JUMP_M: Final[float] = 0.15
"""The bound's floor, m: beyond the widest medial/lateral pair on a leg (a label swap is the
rigid-segment rule's fault, not a seam)."""


class JumpConfigError(LegfootError, ValueError):
    """A frame rate or marker array given to the jump rule is not acceptable."""


def jump_bound_m(rate_hz: float) -> float:
    """The largest step of a marker between two consecutive frames at ``rate_hz`` (Hz) that is
    not a jump, m: ``max(MAX_MARKER_SPEED_M_S / rate_hz, MIN_JUMP_M)``."""
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float, np.number)) or not (
            np.isfinite(rate_hz) and rate_hz > 0):
        raise JumpConfigError(f"rate_hz: expected a positive frame rate in Hz, got {rate_hz!r}")
    return max(MAX_MARKER_SPEED_M_S / float(rate_hz), MIN_JUMP_M)


def _squared_steps(before: Array, after: Array) -> Array:
    """Squared distances (m²) from ``before`` to ``after`` (..., 3), NaN where either is unknown;
    written out per coordinate so that one frame and a whole trial give the same bits."""
    d = after - before
    return d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1] + d[..., 2] * d[..., 2]


def jumped(before: Array, after: Array, bound_m: float) -> bool:
    """Whether any marker steps more than ``bound_m`` (m) from ``before`` to ``after`` (M, 3) m,
    among those known (finite) in both (one compiled call: a streaming stage asks at every frame)."""
    c = np.ascontiguousarray
    return bool(_jumped(c(before, dtype=float), c(after, dtype=float), float(bound_m) * float(bound_m)))


@kernel
def _jumped(before, after, bound_sq):
    """``jumped`` with the bound squared (m²): the squared step of each marker summed as
    ``_squared_steps`` sums it (x, y, then z), so a stream and a whole trial decide alike."""
    for i in range(before.shape[0]):
        d0 = after[i, 0] - before[i, 0]
        d1 = after[i, 1] - before[i, 1]
        d2 = after[i, 2] - before[i, 2]
        if d0 * d0 + d1 * d1 + d2 * d2 > bound_sq:  # NaN compares False: an unknown marker never jumps
            return True
    return False


def jump_frames(markers_m: Array, bound_m: float) -> list[int]:
    """The frames k of a trial ``markers_m`` (n, M, 3) m whose markers ``jumped`` from frame k - 1
    (``bound_m``, m), in order: where a new part of the trial starts."""
    p = np.asarray(markers_m, dtype=float)
    if p.ndim != 3 or p.shape[2] != 3:
        raise JumpConfigError(f"markers_m: expected (frames, markers, 3) in m, got shape {p.shape}")
    if p.shape[0] < 2:
        return []
    over = (_squared_steps(p[:-1], p[1:]) > bound_m * bound_m).any(axis=1)
    return (np.flatnonzero(over) + 1).tolist()


__all__ = ["MAX_MARKER_SPEED_M_S", "MIN_JUMP_M", "JumpConfigError", "jump_bound_m", "jumped", "jump_frames"]
