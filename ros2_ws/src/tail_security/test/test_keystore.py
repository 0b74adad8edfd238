"""The keystore tail_keystore creates: the SROS2 layout, checked with Debian's openssl, and least privilege.

Everything here is read back from the files, not from the policy object that
wrote them: the certificates are verified against the CA by ``openssl
verify``, the governance and permissions by ``openssl smime -verify`` (the
library Fast DDS itself verifies them with), and the grants are read from the
signed content openssl returns. A grant is matched the way DDS-Security
matches it: a topic is allowed when one of the grant's expressions matches it
(fnmatch, ``*`` crossing ``/``).
"""

import fnmatch
import pathlib
import shutil
import stat
import subprocess
import xml.etree.ElementTree as ElementTree

from cryptography import x509

from tail_common.access_policy import ENCLAVES
from tail_common.security import ENCLAVE_FILES
from tail_security.keystore import create_keystore

OPENSSL = shutil.which("openssl")
ROLES = ["plant", "generator", "right_controller", "left_controller", "recorder", "identification", "cbc_driver",
         "monitor", "operator"]


def _openssl(*args):
    # The independent check of the signatures: a failure, not a skip, where Debian's openssl is missing.
    assert OPENSSL is not None, "Debian's openssl is not installed: apt-get install openssl"
    return subprocess.run([OPENSSL, *args], capture_output=True, timeout=30)


def _verified_content(signed: pathlib.Path, ca: pathlib.Path) -> bytes:
    """The S/MIME content once openssl has verified its signature against ``ca`` (assert on failure)."""
    done = _openssl("smime", "-verify", "-text", "-in", str(signed), "-CAfile", str(ca))
    assert done.returncode == 0, done.stderr.decode()
    return done.stdout.replace(b"\r\n", b"\n")


def _grants(keystore):
    """``{enclave path: (publish topics, subscribe topics, root element)}`` from the verified permissions."""
    out = {}
    for role in ROLES:
        d = keystore / "enclaves" / "tail_rig" / role
        root = ElementTree.fromstring(_verified_content(d / "permissions.p7s", d / "permissions_ca.cert.pem"))
        rule = root.find("permissions/grant/allow_rule")
        out[f"/tail_rig/{role}"] = ([t.text for t in rule.findall("publish/topics/topic")],
                                    [t.text for t in rule.findall("subscribe/topics/topic")], root)
    return out


def _allowed(expressions, topic):
    return any(fnmatch.fnmatchcase(topic, e) for e in expressions)


def test_the_keystore_has_the_sros2_layout_and_private_keys_only_for_their_owner(keystore):
    for name in ("ca.cert.pem", "identity_ca.cert.pem", "permissions_ca.cert.pem"):
        assert (keystore / "public" / name).is_file()
    assert (keystore / "public" / "identity_ca.cert.pem").resolve() == (keystore / "public" / "ca.cert.pem")
    assert stat.S_IMODE((keystore / "private").stat().st_mode) == 0o700
    assert stat.S_IMODE((keystore / "private" / "ca.key.pem").stat().st_mode) == 0o600
    assert (keystore / "enclaves" / "governance.p7s").is_file() and (keystore / "enclaves" / "governance.xml").is_file()
    found = sorted(p.parent.relative_to(keystore / "enclaves").as_posix() for p in keystore.glob("enclaves/**/key.pem"))
    assert found == sorted(f"tail_rig/{r}" for r in ROLES) == sorted(p.lstrip("/") for p in ENCLAVES)
    for role in ROLES:
        d = keystore / "enclaves" / "tail_rig" / role
        assert all((d / f).is_file() for f in ENCLAVE_FILES)  # (the six files rmw_dds_common opens)
        assert stat.S_IMODE((d / "key.pem").stat().st_mode) == 0o600
        cert = x509.load_pem_x509_certificate((d / "cert.pem").read_bytes())
        assert cert.subject.rfc4514_string() == f"CN=/tail_rig/{role}"
        assert not cert.extensions.get_extension_for_class(x509.BasicConstraints).value.ca


def test_every_certificate_chains_to_the_ca_and_no_other(keystore, tmp_path):
    other = create_keystore(tmp_path / "other", domain_id=7)
    for role in ROLES:
        cert = keystore / "enclaves" / "tail_rig" / role / "cert.pem"
        done = _openssl("verify", "-CAfile", str(keystore / "public" / "identity_ca.cert.pem"), str(cert))
        assert done.returncode == 0 and done.stdout.decode().strip().endswith(": OK"), done.stderr.decode()
        refused = _openssl("verify", "-CAfile", str(other / "public" / "identity_ca.cert.pem"), str(cert))
        assert refused.returncode != 0


def test_governance_and_permissions_are_signed_by_the_permissions_ca_and_a_changed_byte_breaks_them(
        keystore, tmp_path):
    ca = keystore / "public" / "permissions_ca.cert.pem"
    governance = _verified_content(keystore / "enclaves" / "governance.p7s", ca)
    assert governance == (keystore / "enclaves" / "governance.xml").read_bytes()
    rule = ElementTree.fromstring(governance).find("domain_access_rules/domain_rule")
    assert rule.findtext("domains/id") == "7"
    assert rule.findtext("allow_unauthenticated_participants") == "false"
    assert rule.findtext("enable_join_access_control") == "true"
    topic = rule.find("topic_access_rules/topic_rule")
    assert topic.findtext("topic_expression") == "*"
    assert topic.findtext("data_protection_kind") == "ENCRYPT"  # (AES-GCM: encrypted and authenticated)
    assert topic.findtext("enable_write_access_control") == topic.findtext("enable_read_access_control") == "true"
    # A document whose content was changed after signing, or signed by another CA, does not verify.
    signed = (keystore / "enclaves" / "tail_rig" / "plant" / "permissions.p7s").read_bytes()
    forged = tmp_path / "forged.p7s"
    forged.write_bytes(signed.replace(b"<default>DENY</default>", b"<default>ALLOW</default>"))
    assert forged.read_bytes() != signed
    assert _openssl("smime", "-verify", "-in", str(forged), "-CAfile", str(ca)).returncode != 0
    other = create_keystore(tmp_path / "other", domain_id=7)
    assert _openssl("smime", "-verify", "-in", str(keystore / "enclaves" / "governance.p7s"), "-CAfile",
                    str(other / "public" / "permissions_ca.cert.pem")).returncode != 0


def test_each_permissions_document_is_for_its_own_certificate_on_the_keystores_domain_and_denies_by_default(
        keystore):
    for path, (_, _, root) in _grants(keystore).items():
        grant = root.find("permissions/grant")
        cert = x509.load_pem_x509_certificate((keystore / "enclaves" / path.lstrip("/") / "cert.pem").read_bytes())
        assert grant.findtext("subject_name") == cert.subject.rfc4514_string()
        assert grant.findtext("allow_rule/domains/id") == "7"
        assert grant.findtext("default") == "DENY"
        assert grant.findtext("validity/not_after") == cert.not_valid_after_utc.strftime("%Y-%m-%dT%H:%M:%S")


# What each rig topic or service request may be written by: the least-privilege list.
_SOLE_WRITERS = {
    "rt/excitation/segments": {"/tail_rig/generator", "/tail_rig/cbc_driver"},
    "rt/cbc/points": {"/tail_rig/cbc_driver"},
    "rt/right_tail/command": {"/tail_rig/right_controller"},
    "rt/left_tail/command": {"/tail_rig/left_controller"},
    "rt/right_tail/strain": {"/tail_rig/plant"},
    "rt/left_tail/strain": {"/tail_rig/plant"},
    "rt/base/accel": {"/tail_rig/plant"},
    "rt/clock": {"/tail_rig/plant"},
    "rt/rig/description": {"/tail_rig/plant"},
    "rq/right_tail/tail_controller/set_parametersRequest": {"/tail_rig/operator"},
    "rq/left_tail/tail_controller/set_parameters_atomicallyRequest": {"/tail_rig/operator"},
    "rq/right_tail/enableRequest": {"/tail_rig/operator"},
    "rq/left_tail/enableRequest": {"/tail_rig/operator"},
    "rq/bag_recorder/stopRequest": {"/tail_rig/operator"},
    "rq/identification/identifyRequest": {"/tail_rig/operator"},
    "rq/plant_simulator/set_parametersRequest": set(),
    "rq/excitation_generator/set_parametersRequest": set(),
    "rq/cbc_driver/set_parametersRequest": set(),
    "rq/rig/armRequest": {"/tail_rig/operator"},
    "rq/rig/estopRequest": {"/tail_rig/operator"},
    "rt/rig/estop": {"/tail_rig/operator"},
    "rq/rig_bridge/set_parametersRequest": set(),
}


def test_least_privilege_only_the_named_enclaves_may_write_the_rigs_topics_and_requests(keystore):
    grants = _grants(keystore)
    for topic, writers in _SOLE_WRITERS.items():
        allowed = {path for path, (publish, _, _) in grants.items() if _allowed(publish, topic)}
        assert allowed == writers, topic
    # The plant hears only the controllers' commands; a controller only its own tail's strain.
    _, plant_reads, _ = grants["/tail_rig/plant"]
    assert _allowed(plant_reads, "rt/right_tail/command") and not _allowed(plant_reads, "rt/excitation/progress")
    _, right_reads, _ = grants["/tail_rig/right_controller"]
    assert _allowed(right_reads, "rt/right_tail/strain") and not _allowed(right_reads, "rt/left_tail/strain")
    # The monitor reads everything and asks nothing that changes the rig.
    monitor_writes, monitor_reads, _ = grants["/tail_rig/monitor"]
    assert _allowed(monitor_reads, "rt/right_tail/strain")
    assert _allowed(monitor_writes, "rq/right_tail/tail_controller/get_parametersRequest")
    assert not any(_allowed(monitor_writes, t) for t in _SOLE_WRITERS)
    # Every participant may exchange ROS's graph information.
    assert all(_allowed(publish, "ros_discovery_info") for publish, _, _ in grants.values())
