"""Input and output files checked in one place, so a bad path is one line naming it, never a traceback.

Every file a user names -- a rig, model, program, experiment, base or weight
file, a bag's metadata -- is read through :func:`read_text_file` (missing, a
directory, unreadable, not UTF-8: a :class:`ConfigError` naming the file and
the fix), and every output folder a command will write into is checked with
:func:`check_output_dir` *before* any long work starts (a file in its place,
no permission to create it or write into it).
"""

from __future__ import annotations

import os
import pathlib

import yaml

from .errors import ConfigError

__all__ = ["read_text_file", "load_yaml_file", "check_output_dir", "check_output_file"]


def read_text_file(path: str | os.PathLike, what: str = "file") -> str:
    """The UTF-8 text of ``path``; :class:`ConfigError` (one line) for anything that is not a readable text file."""
    path = pathlib.Path(path)
    if path.is_dir():
        raise ConfigError(f"{what} {path} is a directory; pass a file")
    if not path.is_file():
        raise ConfigError(f"{what} {path} does not exist; pass an existing file")
    try:
        data = path.read_bytes()
    except OSError as err:
        raise ConfigError(f"{what} {path} cannot be read ({err.strerror or err}); check its permissions") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(f"{what} {path} is not UTF-8 text (byte {err.start}: {data[err.start:err.start + 1]!r}); "
                          "pass the text file it should be") from None


def load_yaml_file(path: str | os.PathLike, what: str = "YAML file"):
    """The YAML document in ``path`` (any type); :class:`ConfigError` for an unreadable file or bad YAML."""
    text = read_text_file(path, what)
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        first = str(err).splitlines()[0] if str(err) else "parse error"
        raise ConfigError(f"{path} is not valid YAML ({first}); fix the syntax") from None
    except RecursionError:
        raise ConfigError(f"{path} is nested too deeply to be a configuration file") from None


def check_output_dir(path: str | os.PathLike, what: str = "output directory") -> pathlib.Path:
    """``path`` as a directory that exists or can be created, and is writable; :class:`ConfigError` otherwise.

    Creates nothing: the first existing ancestor must be a writable directory.
    """
    path = pathlib.Path(path)
    if path.exists():
        if not path.is_dir():
            raise ConfigError(f"{what} {path} is a file, not a directory; pass a directory (it is created if missing)")
        if not os.access(path, os.W_OK | os.X_OK):
            raise ConfigError(f"{what} {path} is not writable; pass a directory you may write into")
        return path
    parent = path.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ConfigError(f"{what} {path} cannot be created: {parent} is a file")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"{what} {path} cannot be created: {parent} is not writable")
    return path


def check_output_file(path: str | os.PathLike, what: str = "output file") -> pathlib.Path:
    """``path`` as a file that can be written (its folder exists or can be created; not a directory)."""
    path = pathlib.Path(path)
    if path.is_dir():
        raise ConfigError(f"{what} {path} is a directory; pass a file name")
    if path.exists() and not os.access(path, os.W_OK):
        raise ConfigError(f"{what} {path} is not writable")
    check_output_dir(path.absolute().parent, f"folder of {what} {path}")
    return path
