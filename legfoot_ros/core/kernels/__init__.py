"""Compiled (numba) kernels of the core, by job; their Python callers live in the core modules.

* ``rows``: the constraint rows of ``model``/``kinematics`` (residual and Jacobian, velocity and
  acceleration right-hand sides, row weights of the drivers, driver angles), the reactions and
  external forces of ``dynamics``, the closed-form forward kinematics, and their whole-trial
  (batch) loops;
* ``filters``: the streaming filters of ``filters`` (causal step, fixed-lag push and estimate);
* ``streaming``: one frame of marker kinematics for ``streaming`` and ``protocol`` (segment
  frames, driver angles, derivative stencils, loaded region, planted test, marker map);
* ``solve``: one frame of inverse dynamics in one call (the ``rows`` kernels in sequence and a
  sparse-aware LU), and its whole-trial loop;
* ``geometry``: small 3-D helpers (cross and triple products, rotations, frames, quaternions).

Model/data split (as Pinocchio's ``Model``/``Data``): a kernel takes the fixed arrays of its
model as one ``typing.NamedTuple`` of tables (``rows.ConstraintTables``, ``rows.TreeTables``,
``filters.LagTables``, ...), built once per model, and the per-call inputs and preallocated
outputs or workspace as arrays. Numpy references of the kernels are in the tests, which compare
the two (``test/test_core_streaming.py``, ``test/test_core_filters.py``, ...).

Passing tables from Python: numba's dispatcher types every argument on every call, and a
NamedTuple it fingerprints with its class and field names each time (measured: ``rows.position``
with the 9-field ``ConstraintTables`` 2.4 us per call given the plain tuple, 3.5 us given the
NamedTuple); a plain tuple of arrays costs about what the same arrays cost as positional
arguments. So per-frame callers pass ``packed(tables)``, the plain tuple of the same arrays (kept
next to the NamedTuple, built once), and every kernel starts by naming it again
(``ConstraintTables(*tables)``, which only tells the compiler the members' names); a kernel
therefore takes either form.

Compiling: every kernel is decorated with ``compiled.kernel``: built ahead of time into one
extension module (``legfoot compile-kernels``; ``./dev env``, pip and colcon run it), or, as a
development fallback, numba's ``@njit(cache=True)`` (see ``compiled``). Under the fallback numba
checks only the source file of a cached function, not the files of the kernels it calls: after
editing ``geometry.py`` (called from the other three), delete this package's ``__pycache__`` (or
touch the calling modules) so the callers are recompiled. The built module is rebuilt after any
kernel source changes.
"""

from __future__ import annotations

from typing import Any, NamedTuple


def packed(tables: NamedTuple) -> tuple[Any, ...]:
    """The plain tuple of a tables NamedTuple, for passing from Python on a per-frame path
    (see the package docstring: typed as fast as positional arrays)."""
    return tuple(tables)
