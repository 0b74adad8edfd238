"""What a secure bring-up adds to each process: its enclave argument and the ROS_SECURITY_* environment.

A :class:`Security` names the keystore and rcl's strategy; the bring-ups
(``tail_bringup``'s process graph, launch files and main job) call
:meth:`Security.check` once before they start anything -- the keystore, every
enclave they will use and the middleware's plugins, each failure one line --
then start every node with :meth:`Security.environment` and
``--ros-args --enclave <path>`` (:meth:`Security.ros_arguments`), the enclave
of its role (:func:`tail_common.access_policy.enclave_of_node`).

``Enforce`` is the default: a node that cannot get its enclave does not start.
``Permissive`` (rcl: run without security when the enclave is not found) is
offered because ROS offers it, but it protects nothing against a missing
enclave; the check still refuses one.
"""

from __future__ import annotations

import dataclasses
import datetime
import os
import pathlib
from typing import Iterable, Mapping

from tail_common.security import KeystoreError, check_keystore, security_support

__all__ = ["Security", "STRATEGIES"]

STRATEGIES = ("Enforce", "Permissive")


@dataclasses.dataclass(frozen=True)
class Security:
    """DDS-Security for a bring-up: the keystore and rcl's strategy (module docstring)."""

    keystore: pathlib.Path
    strategy: str = "Enforce"

    def __post_init__(self) -> None:
        object.__setattr__(self, "keystore", pathlib.Path(self.keystore).absolute())
        if self.strategy not in STRATEGIES:
            raise KeystoreError(f"security strategy {self.strategy!r} is unknown; accepted: {', '.join(STRATEGIES)}")

    def check(self, enclaves: Iterable[str], now: datetime.datetime | None = None) -> None:
        """Refuse (one line) a keystore, an enclave or a middleware that cannot run ``enclaves``."""
        check_keystore(self.keystore, enclaves, now)
        support = security_support()
        if support.available is False:
            raise KeystoreError(f"cannot run the rig in its enclaves: {support.reason}")

    def environment(self, env: Mapping[str, str] | None = None) -> dict[str, str]:
        """``env`` (default: this process's) with security enabled on this keystore."""
        out = dict(os.environ if env is None else env)
        out.update(ROS_SECURITY_ENABLE="true", ROS_SECURITY_STRATEGY=self.strategy,
                   ROS_SECURITY_KEYSTORE=str(self.keystore))
        out.pop("ROS_SECURITY_ENCLAVE_OVERRIDE", None)  # (it would put every node in one enclave)
        return out

    @staticmethod
    def ros_arguments(enclave: str) -> list[str]:
        """The ``--ros-args`` items that put a process in ``enclave``."""
        return ["--enclave", enclave]
