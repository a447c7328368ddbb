"""Exception classes of the core, each on a builtin so callers may catch either."""


class HvrocError(Exception):
    """Base class of every error the package raises on purpose."""


class DimensionError(HvrocError, ValueError):
    """An array has the wrong shape."""


class ParameterError(HvrocError, ValueError):
    """A parameter value is out of range, not finite, or inconsistent."""


class ConvergenceError(HvrocError, RuntimeError):
    """An iterative solver did not converge."""
