"""pytest set-up of tail_security's tests: the shared ROS isolation and one keystore for the whole session."""

import pytest

from tail_common.testing import configure_environment, ros_domain, ros_env  # noqa: F401 (fixtures)
from tail_security.keystore import create_keystore

configure_environment()


@pytest.fixture(scope="session")
def keystore(tmp_path_factory):
    """A keystore of every enclave of the rig, for domain 7 (read only: tests that break one copy it)."""
    return create_keystore(tmp_path_factory.mktemp("keystore") / "ks", domain_id=7)
