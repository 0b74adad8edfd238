"""The session id on the wire: which run of which rig a message belongs to.

Two graphs on one DDS domain (two users, a test beside a running rig) see
each other's topics; the session id keeps their traffic apart. The rig names
its session in the rig description (:mod:`tail_common.rig_description`), and
every message whose content a node acts on carries it:

* per-sample messages (``sensor_msgs/JointState`` strain and commands,
  ``geometry_msgs/AccelStamped``): the header's ``frame_id`` is
  ``<frame>@<session id>`` (:func:`tag_frame`, :func:`frame_session`) --
  common_interfaces has no other string field on them, and the frame name
  stays readable before the ``@``;
* excitation segments: their ``session_id`` field (:mod:`tail_common.segments`).

A node drops and counts a message of another session (or of none), never
fatal. The session id is not a credential (anyone on the domain reads it from
the description); it separates graphs that are not hostile. Authentication is
DDS-Security's job.
"""

from __future__ import annotations

import re

from .errors import ConfigError

__all__ = ["SEPARATOR", "tag_frame", "frame_session", "check_session_id"]

SEPARATOR = "@"
_SESSION = re.compile(r"[A-Za-z0-9_.-]{1,64}")


def check_session_id(session_id: str, where: str = "session_id") -> str:
    """``session_id`` if it is 1-64 letters, digits, ``_``, ``.`` or ``-``; else a one-line ConfigError."""
    if not isinstance(session_id, str) or not _SESSION.fullmatch(session_id):
        raise ConfigError(f"{where} = {session_id!r} must be 1-64 letters, digits, '_', '.' or '-'")
    return session_id


def tag_frame(frame: str, session_id: str) -> str:
    """The ``frame_id`` of a message of ``session_id`` in ``frame``: ``right_tail_gage@3f2a...``."""
    return f"{frame}{SEPARATOR}{session_id}"


def frame_session(frame_id: str) -> str | None:
    """The session a ``frame_id`` names (the text after the last ``@``), None if it names none."""
    if not isinstance(frame_id, str) or SEPARATOR not in frame_id:
        return None
    return frame_id.rsplit(SEPARATOR, 1)[1] or None
