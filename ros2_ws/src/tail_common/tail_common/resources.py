"""Locate a package's shipped configuration files.

From a source checkout the files sit beside the Python package
(``src/<pkg>/config``); from a colcon install they are in
``share/<pkg>/config``, found through the ament index.
"""

from __future__ import annotations

import pathlib

from .errors import ConfigError

__all__ = ["package_config_path", "config_path"]


def package_config_path(package: str, module_file: str, name: str) -> pathlib.Path:
    """Path of ``config/<name>`` of ``package``, whose module file is ``module_file``."""
    source = pathlib.Path(module_file).resolve().parents[1] / "config" / name
    if source.is_file():
        return source
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:  # pragma: no cover - ament_index ships with rclpy
        raise ConfigError(f"config/{name} of {package} not found beside the source and no ament index") from None
    try:
        installed = pathlib.Path(get_package_share_directory(package)) / "config" / name
    except PackageNotFoundError:
        raise ConfigError(
            f"{package} is not installed and config/{name} is not beside its source; "
            "build the workspace (scripts/setup.sh) and source install/setup.bash"
        ) from None
    if not installed.is_file():
        raise ConfigError(f"{installed} does not exist; rebuild the workspace (scripts/setup.sh)")
    return installed


def config_path(name: str) -> pathlib.Path:
    """Path of one of tail_common's config files (the identified plant parameters)."""
    return package_config_path("tail_common", __file__, name)
