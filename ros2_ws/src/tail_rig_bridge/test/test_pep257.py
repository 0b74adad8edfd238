"""The ament_pep257 linter over this package: the numpydoc convention the project writes in.

Not reported: missing docstrings (D100-D107), as in ament's own convention (a test function's name says
what it checks), and D401: a summary may name what a function gives (a noun phrase, "Steady amplitude
of ...") as well as what it does.
"""

import pathlib

import pytest
from ament_pep257.main import main

PACKAGE = pathlib.Path(__file__).resolve().parents[1]
NOT_REPORTED = ["D100", "D101", "D102", "D103", "D104", "D105", "D106", "D107", "D401", "D403"]


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=["--convention", "numpy", "--add-ignore", *NOT_REPORTED, "--", str(PACKAGE)])
    assert rc == 0, "Found docstring style errors (ament_pep257 prints them above)"
