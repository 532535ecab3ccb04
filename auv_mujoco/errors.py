"""Domain exceptions. The CLI turns them into one line and an exit code."""


class AuvMujocoError(Exception):
    """Base class of every error this package raises on purpose."""


class ConfigError(AuvMujocoError, ValueError):
    """Bad user input: a parameter, scenario key or topology that cannot be used (exit code 2)."""


class DivergenceError(AuvMujocoError, RuntimeError):
    """The simulation produced NaN/Inf or a MuJoCo warning (exit code 3).

    Attributes:
        t_s: simulated time at which the divergence was detected.
        vehicle: name of the first vehicle whose state is not finite (or None).
    """

    def __init__(self, message: str, *, t_s: float, vehicle: str | None = None):
        super().__init__(message)
        self.t_s = t_s
        self.vehicle = vehicle
