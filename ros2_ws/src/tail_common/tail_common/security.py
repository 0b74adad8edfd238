"""Is this process's DDS-Security usable? The keystore checks and the middleware's plugins (ROS-free).

Every node's main (:func:`tail_common.ros.node_main.run_node`) calls
:func:`check_process_security` before rclpy starts, and the bring-ups call
:func:`check_keystore` for every enclave before they start a process, so a
bad keystore is one line (a :class:`KeystoreError`, exit code 2) instead of
rcl's multi-line error from every process. :func:`check_keystore` refuses:

* a keystore directory that does not exist, or is not a keystore (no
  ``enclaves/governance.p7s``, no CA certificate);
* an enclave that the keystore lacks, or one of its six files;
* a certificate (the CA's or an enclave's) that has expired or is not yet
  valid, and permissions whose validity has ended;
* an enclave certificate the keystore's CA did not sign, or whose subject is
  not its enclave's path (a directory copied from another keystore).

rcl itself says only ``SECURITY ERROR: directory ... does not exist`` for a
missing enclave (in Enforce mode; in Permissive mode the node runs without
security), and Fast DDS reports an expired certificate as a failed
participant creation in its log.

**The plugins.** Found on the Jazzy wheels this project installs from PyPI
(``ros-fastrtps`` 2.14.5, ``ros-rmw-fastrtps-shared-cpp`` 8.4.3), and tested in
``tail_security/test/test_plugins.py``:

* ``libfastrtps.so.2.14.5`` was built without ``-DSECURITY=ON``: it exports
  no ``eprosima::fastrtps::rtps::security::`` symbol (no ``SecurityManager``,
  no ``PKIDH`` authentication, no ``Permissions`` access control, no
  ``AESGCMGMAC`` cryptography) and holds none of the plugins' names
  (``builtin.PKI-DH``, ``builtin.Access-Permissions``, ``builtin.AES-GCM-GMAC``);
* ``librmw_fastrtps_shared_cpp.so`` was compiled with ``HAVE_SECURITY`` off: it
  holds that branch's message, ``This Fast DDS version doesn't have the
  security libraries / Please compile Fast DDS using the -DSECURITY=ON CMake
  option``, which it returns for *every* participant rcl hands an enclave to;
* so, with ``ROS_SECURITY_ENABLE=true``: in ``Enforce`` mode a node whose
  enclave exists fails at creation with that message, and one whose enclave
  does not exist fails earlier, in rcl (``SECURITY ERROR: directory
  '<keystore>/enclaves/<enclave>' does not exist``); in ``Permissive`` mode a
  node whose enclave does not exist starts *without* security, and one whose
  enclave exists fails exactly as in Enforce mode. Nothing in these wheels
  runs a node in its enclave.

:func:`security_support` tells which case the running middleware is in, from
the libraries themselves as the dynamic loader finds them. It knows
rmw_fastrtps (the Jazzy default); for another RMW it says it cannot tell.
"""


from __future__ import annotations

import ctypes
import dataclasses
import datetime
import mmap
import os
import pathlib
import xml.etree.ElementTree as ElementTree
from typing import Iterable

from cryptography import x509
from cryptography.exceptions import InvalidSignature

from .errors import ConfigError
from .ros_arguments import ros_argument_values

__all__ = ["KeystoreError", "ENCLAVE_FILES", "enclave_dir", "check_keystore", "keystore_enclaves", "SecuritySupport",
           "security_support", "loaded_library_path", "check_process_security", "FASTRTPS_NO_SECURITY_MESSAGE",
           "FASTDDS_PLUGIN_NAMES"]

#: The files an enclave directory must hold (rmw_dds_common's list).
ENCLAVE_FILES = ("identity_ca.cert.pem", "cert.pem", "key.pem", "permissions_ca.cert.pem", "governance.p7s",
                 "permissions.p7s")

_CREATE_HINT = "create one with: tail_keystore create DIR"


class KeystoreError(ConfigError):
    """A keystore is missing, incomplete, expired or not this rig's: one line naming it and the fix."""


def enclave_dir(keystore: pathlib.Path | str, enclave_path: str) -> pathlib.Path:
    """``KEYSTORE/enclaves/<enclave path>``: where rcl looks for an enclave."""
    return pathlib.Path(keystore) / "enclaves" / enclave_path.lstrip("/")


def _load(path: pathlib.Path, what: str) -> x509.Certificate:
    try:
        return x509.load_pem_x509_certificate(path.read_bytes())
    except (OSError, ValueError) as err:
        raise KeystoreError(f"{what} {path} cannot be read as a PEM certificate ({err}); {_CREATE_HINT}") from None


def _check_dates(cert: x509.Certificate, what: str, now: datetime.datetime) -> None:
    if now > cert.not_valid_after_utc:
        raise KeystoreError(f"{what} expired on {cert.not_valid_after_utc:%Y-%m-%d %H:%M} UTC; create a new keystore "
                            "(tail_keystore create DIR) and restart the rig with it")
    if now < cert.not_valid_before_utc:
        raise KeystoreError(f"{what} is not valid before {cert.not_valid_before_utc:%Y-%m-%d %H:%M} UTC (is this "
                            "machine's clock right?)")


def keystore_enclaves(keystore: pathlib.Path | str) -> list[str]:
    """The enclave paths a keystore holds (every directory with a ``key.pem`` under ``enclaves/``)."""
    root = pathlib.Path(keystore) / "enclaves"
    return sorted("/" + p.parent.relative_to(root).as_posix() for p in root.glob("**/key.pem"))


def check_keystore(keystore: pathlib.Path | str, enclaves: Iterable[str] = (),
                   now: datetime.datetime | None = None) -> pathlib.Path:
    """Check ``keystore`` and each of ``enclaves`` (module docstring); returns the keystore's absolute path."""
    keystore = pathlib.Path(keystore)
    now = now or datetime.datetime.now(datetime.timezone.utc)
    if not keystore.is_dir():
        raise KeystoreError(f"keystore {keystore} does not exist; {_CREATE_HINT}")
    governance = keystore / "enclaves" / "governance.p7s"
    ca_path = keystore / "public" / "permissions_ca.cert.pem"
    for needed in (governance, ca_path, keystore / "public" / "identity_ca.cert.pem"):
        if not needed.is_file():
            raise KeystoreError(f"{keystore} is not a keystore: {needed.relative_to(keystore)} is missing; "
                                f"{_CREATE_HINT}")
    ca = _load(ca_path, "the keystore's CA certificate")
    _check_dates(ca, f"the CA certificate of keystore {keystore}", now)
    for path in enclaves:
        d = enclave_dir(keystore, path)
        if not d.is_dir():
            known = keystore_enclaves(keystore)
            raise KeystoreError(f"keystore {keystore} has no enclave {path} ({d} does not exist; it has "
                                f"{', '.join(known) or 'none'}); create a keystore with every rig enclave: "
                                "tail_keystore create DIR")
        missing = [f for f in ENCLAVE_FILES if not (d / f).is_file()]
        if missing:
            raise KeystoreError(f"enclave {path} of keystore {keystore} lacks {', '.join(missing)}; {_CREATE_HINT}")
        cert = _load(d / "cert.pem", f"the certificate of enclave {path}")
        _check_dates(cert, f"the certificate of enclave {path} in {keystore}", now)
        try:
            cert.verify_directly_issued_by(ca)
        except (InvalidSignature, ValueError, TypeError) as err:  # (InvalidSignature has no message)
            raise KeystoreError(f"the certificate of enclave {path} was not signed by the CA of keystore {keystore} "
                                f"({type(err).__name__}); {_CREATE_HINT}") from None
        subject = cert.subject.rfc4514_string()
        if subject != f"CN={path}":
            raise KeystoreError(f"the certificate in enclave {path} of {keystore} is for {subject!r}, not "
                                f"CN={path}; {_CREATE_HINT}")
        _check_permissions_validity(d / "permissions.xml", path, now)
    return keystore.resolve()


def _check_permissions_validity(path: pathlib.Path, enclave: str, now: datetime.datetime) -> None:
    """The validity of the (readable copy of the) permissions: refused when it has ended."""
    if not path.is_file():
        return  # (the signed permissions.p7s is what DDS reads; the XML copy is for people)
    try:
        end = ElementTree.parse(path).find("permissions/grant/validity/not_after")
        not_after = datetime.datetime.fromisoformat(end.text).replace(tzinfo=datetime.timezone.utc)
    except (ElementTree.ParseError, AttributeError, TypeError, ValueError):
        raise KeystoreError(f"the permissions of enclave {enclave} ({path}) cannot be read; {_CREATE_HINT}") from None
    if now > not_after:
        raise KeystoreError(f"the permissions of enclave {enclave} expired on {not_after:%Y-%m-%d %H:%M} UTC; create "
                            "a new keystore (tail_keystore create DIR)")


#: rmw_fastrtps_shared_cpp's message when built without security (its first line).
FASTRTPS_NO_SECURITY_MESSAGE = "This Fast DDS version doesn't have the security libraries"
#: Names a Fast DDS built with the security plugins holds (the plugins' property values).
FASTDDS_PLUGIN_NAMES = ("builtin.PKI-DH", "builtin.Access-Permissions", "builtin.AES-GCM-GMAC")


@dataclasses.dataclass(frozen=True)
class SecuritySupport:
    """What the middleware can do: ``available`` True, False, or None (cannot tell), and why (one line)."""

    available: bool | None
    rmw: str
    reason: str


def loaded_library_path(name: str) -> str | None:
    """Path of shared library ``name`` as the dynamic loader finds it (None if it cannot be loaded)."""
    try:
        ctypes.CDLL(name)
    except OSError:
        return None
    with open("/proc/self/maps") as maps:
        for line in maps:
            path = line.split(maxsplit=5)[-1].strip()
            if os.path.basename(path).startswith(name.split(".so")[0] + ".so"):
                return path
    return None


def _holds(path: str, needle: bytes) -> bool:
    with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as data:
        return data.find(needle) >= 0


def security_support() -> SecuritySupport:
    """Whether the RMW in use (``RMW_IMPLEMENTATION``, default rmw_fastrtps_cpp) can run DDS-Security (module doc)."""
    rmw = os.environ.get("RMW_IMPLEMENTATION") or "rmw_fastrtps_cpp"
    if rmw not in ("rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp"):
        return SecuritySupport(None, rmw, f"{rmw}: not checked (only rmw_fastrtps is known here); rcl will say")
    shared = loaded_library_path("librmw_fastrtps_shared_cpp.so")
    if shared is None:
        return SecuritySupport(None, rmw, "librmw_fastrtps_shared_cpp.so cannot be loaded; is ROS 2 set up?")
    if _holds(shared, FASTRTPS_NO_SECURITY_MESSAGE.encode()):
        fastdds = loaded_library_path("libfastrtps.so")
        lacking = [n for n in FASTDDS_PLUGIN_NAMES if fastdds and not _holds(fastdds, n.encode())]
        also = f" and {fastdds} lacks {', '.join(lacking)}" if lacking else ""
        return SecuritySupport(False, rmw, (
            f"the DDS-Security plugins are missing: {shared} was built without them (\"{FASTRTPS_NO_SECURITY_MESSAGE}"
            f"\"){also} -- the PyPI wheels are built so; install ROS 2 Jazzy from the ROS apt repository (its Fast "
            "DDS has them) or build Fast DDS with -DSECURITY=ON"))
    return SecuritySupport(True, rmw, f"{shared} was built with DDS-Security")


def _enclave_argument(argv) -> str | None:
    """The ``--enclave`` (or ``-e``) of the ``--ros-args`` in ``argv``, None if none is given."""
    given = [value for _, value in ros_argument_values(argv, ("--enclave", "-e")) if value is not None]
    return given[0] if given else None


def check_process_security(argv, env=None, now: datetime.datetime | None = None) -> str | None:
    """Check what rcl will do with this process's security settings, before it does (one line on failure).

    Does nothing unless ``ROS_SECURITY_ENABLE=true``. Then the process's
    enclave (``ROS_SECURITY_ENCLAVE_OVERRIDE``, else ``--ros-args --enclave``,
    else ``/``) must be in the keystore and valid, and the middleware must
    carry the plugins -- in ``Enforce`` mode always; in ``Permissive`` mode
    when the enclave exists (rcl then uses it). Returns a warning line when
    Permissive mode will run the process *without* security (its enclave is
    not in the keystore), else None. KeystoreError otherwise.
    """
    env = os.environ if env is None else env
    if env.get("ROS_SECURITY_ENABLE", "").lower() != "true":
        return None
    strategy = env.get("ROS_SECURITY_STRATEGY", "") or "Permissive"  # (rcl's default)
    keystore = env.get("ROS_SECURITY_KEYSTORE", "")
    enclave = env.get("ROS_SECURITY_ENCLAVE_OVERRIDE") or _enclave_argument(argv) or "/"
    if strategy == "Permissive" and not (keystore and enclave_dir(keystore, enclave).is_dir()):
        return (f"ROS_SECURITY_STRATEGY=Permissive and enclave {enclave} is not in keystore {keystore or '(unset)'}: "
                "this process runs WITHOUT DDS-Security")
    if not keystore:
        raise KeystoreError("ROS_SECURITY_ENABLE=true but ROS_SECURITY_KEYSTORE is not set; point it at a keystore "
                            f"({_CREATE_HINT})")
    check_keystore(keystore, [enclave], now)
    support = security_support()
    if support.available is False:
        raise KeystoreError(f"cannot run in enclave {enclave}: {support.reason}")
    return None
