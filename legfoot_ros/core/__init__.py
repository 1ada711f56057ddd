"""The ROS-free numerical core: anthropometry, the natural-coordinate model, kinematic analysis
and inverse dynamics. Imports numpy, scipy and numba only.

The names below are imported on first use (PEP 562), so that ``import legfoot_ros.core.errors``
(every command line module does) does not load numba and the compiled kernels.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_EXPORTS = {
    "Anthropometry": "anthropometry", "Subject": "anthropometry", "scale_subject": "anthropometry",
    "DOF_NAMES": "conventions", "REACTION_JOINTS": "conventions",
    "ExternalLoad": "dynamics", "FrameResult": "dynamics", "InverseDynamicsSolver": "dynamics",
    "TrialResult": "dynamics", "inverse_dynamics_trial": "dynamics",
    "ConvergenceError": "errors", "InvalidDriverError": "errors", "InvalidForceError": "errors",
    "InvalidSubjectError": "errors", "LegfootError": "errors",
    "DriverSample": "kinematics", "LegFootModel": "model",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
