"""Named errors of the numerical core.

Each message says what was expected and what came, and names the argument,
field or driver concerned.
"""

from __future__ import annotations


def printable(text: object, limit: int = 200) -> str:
    """``text`` for a one-line terminal message: characters that are not printable (control
    bytes, newlines, escape sequences of a damaged file) written as Python escapes (``\\x1b``,
    ``\\n``), and at most ``limit`` characters, the rest counted."""
    s = str(text)
    out = "".join(c if c.isprintable() else repr(c)[1:-1] for c in s)
    if len(out) > limit:
        out = f"{out[:limit]}... ({len(out) - limit} more characters)"
    return out


class LegfootError(Exception):
    """Base class of every error raised on purpose by legfoot_ros."""


class InvalidSubjectError(LegfootError, ValueError):
    """A subject parameter (mass, height, foot length, side) is not acceptable."""

    def __init__(self, argument: str, message: str) -> None:
        self.argument = argument
        super().__init__(f"{argument}: {message}")


class InvalidDriverError(LegfootError, ValueError):
    """Driver values (joint angles, knee pose) are malformed or inconsistent."""


class InvalidForceError(LegfootError, ValueError):
    """An external force sample (ground reaction force) is malformed."""


class ConvergenceError(LegfootError, RuntimeError):
    """Newton-Raphson position analysis did not reach the tolerance."""

    def __init__(self, frame: int | None, iterations: int, residual: float, tolerance: float) -> None:
        self.frame = frame
        self.iterations = iterations
        self.residual = residual
        self.tolerance = tolerance
        where = "" if frame is None else f" at frame {frame}"
        super().__init__(
            f"position analysis did not converge{where}: constraint residual {residual:.3e} "
            f"after {iterations} iterations, expected <= {tolerance:.1e}"
        )


class SingularConfigurationError(LegfootError, RuntimeError):
    """The constraint Jacobian is singular (the drivers do not fix the configuration)."""
