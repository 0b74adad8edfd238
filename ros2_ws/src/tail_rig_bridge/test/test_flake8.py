"""The ament_flake8 linter over this package (``colcon test`` runs it; config: the package's setup.cfg)."""

import pathlib

import pytest
from ament_flake8.main import main_with_errors

PACKAGE = pathlib.Path(__file__).resolve().parents[1]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    rc, errors = main_with_errors(argv=["--config", str(PACKAGE / "setup.cfg"), str(PACKAGE)])
    assert rc == 0, f"Found {len(errors)} code style errors / warnings:\n" + "\n".join(errors)
