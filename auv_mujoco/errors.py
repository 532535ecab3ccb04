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


class CommandError(DivergenceError):
    """A follower's law returned a command the plant cannot take: not a float array of shape (3,) (exit code 3,
    as for a non-finite command); the run keeps what was recorded before."""


class LawRuntimeError(AuvMujocoError, RuntimeError):
    """A follower's law raised an exception while the run went on, ``SystemExit`` included (exit code 5); the
    message carries the law's traceback (it is the user's code), and the run keeps what was recorded before.

    Attributes:
        follower: the follower whose law raised.
        t_s: simulated time of the failing step.
    """

    def __init__(self, message: str, *, follower: str, t_s: float):
        super().__init__(message)
        self.follower = follower
        self.t_s = t_s
