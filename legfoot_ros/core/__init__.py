"""The ROS-free numerical core: anthropometry, the natural-coordinate model, kinematic analysis
and inverse dynamics. Imports numpy, scipy and numba only."""

from .anthropometry import Anthropometry, Subject, scale_subject
from .conventions import DOF_NAMES, REACTION_JOINTS
from .dynamics import ExternalLoad, FrameResult, InverseDynamicsSolver, TrialResult, inverse_dynamics_trial
from .errors import ConvergenceError, InvalidDriverError, InvalidForceError, InvalidSubjectError, LegfootError
from .kinematics import DriverSample
from .model import LegFootModel

__all__ = [
    "Anthropometry", "Subject", "scale_subject", "DOF_NAMES", "REACTION_JOINTS", "ExternalLoad",
    "FrameResult", "InverseDynamicsSolver", "TrialResult", "inverse_dynamics_trial", "ConvergenceError",
    "InvalidDriverError", "InvalidForceError", "InvalidSubjectError", "LegfootError", "DriverSample",
    "LegFootModel",
]
