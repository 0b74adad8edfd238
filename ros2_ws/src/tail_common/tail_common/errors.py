"""The testbed's errors: one small hierarchy, in one module (after python-control's ``exception.py``).

Every error the testbed raises on purpose is a :class:`TestbedError`, and its
message is one line that names the problem and the fix, so a command can print
it as is and exit with code 2 (configuration) or 3 (a fault of the rig).

=========================  ==================================================================
error                      raised when
=========================  ==================================================================
:class:`ConfigError`       a configuration value, file, message or command-line argument is
                           missing, unknown, of the wrong type or out of range
:class:`BagError`          a bag cannot be written or read (a :class:`ConfigError`: bad input)
:class:`ConvergenceError`  a Newton iteration of the analysis did not converge
:class:`EscapeFault`       a tail left its softening potential well: the run stops, never NaN
:class:`InvalidRunError`   a lockstep run's samples were changed by a wall-clock fallback (a
                           timeout, a watchdog): the run finished but is not the deterministic one
=========================  ==================================================================
"""

from __future__ import annotations

__all__ = ["TestbedError", "ConfigError", "BagError", "ConvergenceError", "EscapeFault", "InvalidRunError"]


class TestbedError(Exception):
    """Base of every error the testbed raises on purpose; the message is one line."""

    __test__ = False  # (not a pytest test class, whatever its name)


class ConfigError(TestbedError, ValueError):
    """A configuration value is missing, unknown, of the wrong type or out of range.

    The message is one line and names the field, the problem and the fix.
    """


class BagError(ConfigError):
    """A bag cannot be written or read: the message is one line and names the bag."""


class ConvergenceError(TestbedError, ValueError):
    """Newton's method did not converge; the message says from where and how far it got."""


class EscapeFault(TestbedError, RuntimeError):
    """A tail left the softening potential well: the model no longer applies.

    Attributes give where it happened so the fault can be reported instead of
    publishing NaN or a diverging number.
    """

    def __init__(self, t_s: float, tail: str, strain_ue: float, limit_ue: float):
        self.t_s = t_s
        self.tail = tail
        self.strain_ue = strain_ue
        self.limit_ue = limit_ue
        super().__init__(
            f"{tail} tail escaped the potential well at t = {t_s:.4f} s "
            f"(|u| = {abs(strain_ue):.4g} ue > {limit_ue:.4g} ue): the response left the model's validity; "
            "lower the excitation or add damping/control"
        )


class InvalidRunError(TestbedError, RuntimeError):
    """A lockstep run finished, but a wall-clock fallback fired in it: its samples are not the deterministic ones.

    The message names the fallback and the rig time; the run's bag (if any)
    is complete and kept, and says the same in the plant's diagnostics.
    """
