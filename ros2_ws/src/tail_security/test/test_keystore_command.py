"""tail_keystore create / check / list: what it writes is what check accepts; a bad keystore is one line, code 2."""

import datetime
import os
import shutil
import subprocess

import pytest

from tail_common.security import KeystoreError, check_keystore
from tail_common.testing import installed_executable
from tail_security.keystore import create_keystore


def _run(*args, env=None):
    p = subprocess.run([str(installed_executable("tail_security", "tail_keystore")), *args], capture_output=True,
                       text=True, timeout=60, env=env)
    return p.returncode, [line for line in p.stdout.splitlines() if line.strip()], [
        line for line in p.stderr.splitlines() if line.strip()]


def test_create_then_check_and_list_accept_the_new_keystore(tmp_path):
    code, out, err = _run("create", str(tmp_path / "ks"), "--domain-id", "12", "--days", "30")
    assert code == 0 and not err, err
    assert out[0].startswith(f"created keystore {tmp_path / 'ks'}: 9 enclaves") and "valid 30 days" in out[0]
    checked = f"keystore {tmp_path / 'ks'}: ok (9 enclaves checked; 10 signed documents verified with openssl)"
    assert _run("check", str(tmp_path / "ks"))[:2] == (0, [checked])
    code, listing, _ = _run("list", str(tmp_path / "ks"))
    assert code == 0 and "/tail_rig/right_controller" in listing and len(listing) == 9
    # Nothing is overwritten.
    code, _, err = _run("create", str(tmp_path / "ks"))
    assert code == 2 and len(err) == 1 and "exists and is not an empty directory" in err[0]


def _copy(keystore, tmp_path):
    target = tmp_path / "copy"
    shutil.copytree(keystore, target, symlinks=True)
    return target


def _missing_enclave(ks, tmp_path):
    shutil.rmtree(ks / "enclaves" / "tail_rig" / "left_controller")
    return "has no enclave /tail_rig/left_controller"


def _missing_file(ks, tmp_path):
    os.remove(ks / "enclaves" / "tail_rig" / "plant" / "permissions.p7s")
    return "enclave /tail_rig/plant of keystore"


def _foreign_certificate(ks, tmp_path):
    other = create_keystore(tmp_path / "other")
    for name in ("cert.pem", "key.pem"):
        os.remove(ks / "enclaves" / "tail_rig" / "recorder" / name)
        shutil.copy(other / "enclaves" / "tail_rig" / "recorder" / name, ks / "enclaves" / "tail_rig" / "recorder")
    return "the certificate of enclave /tail_rig/recorder was not signed by the CA of keystore"


def _swapped_certificate(ks, tmp_path):
    d = ks / "enclaves" / "tail_rig"
    os.remove(d / "operator" / "cert.pem")
    shutil.copy(d / "monitor" / "cert.pem", d / "operator" / "cert.pem")
    return "the certificate in enclave /tail_rig/operator of"


def _forged_permissions(ks, tmp_path):
    assert shutil.which("openssl") is not None, "no openssl on the PATH (apt-get install openssl)"  # (a failure)
    path = ks / "enclaves" / "tail_rig" / "monitor" / "permissions.p7s"
    signed = path.read_bytes()
    os.remove(path)  # (a copy of the keystore: its files are not the session keystore's)
    path.write_bytes(signed.replace(b"<default>DENY</default>", b"<default>ALLOW</default>"))
    return f"the signature of {path} does not verify against"


def _not_a_keystore(ks, tmp_path):
    os.remove(ks / "enclaves" / "governance.p7s")
    return "is not a keystore: enclaves/governance.p7s is missing"


@pytest.mark.parametrize("damage", [_missing_enclave, _missing_file, _foreign_certificate, _swapped_certificate,
                                    _forged_permissions, _not_a_keystore])
def test_a_damaged_keystore_is_refused_in_one_line_naming_what_is_wrong(keystore, tmp_path, damage):
    ks = _copy(keystore, tmp_path)
    expected = damage(ks, tmp_path)
    code, out, err = _run("check", str(ks))
    assert code == 2 and not out and len(err) == 1, err
    assert err[0].startswith("tail_keystore: error: ") and expected in err[0], err[0]


def test_an_expired_keystore_and_a_missing_one_are_refused_in_one_line(tmp_path):
    created = datetime.datetime(2020, 1, 1, tzinfo=datetime.timezone.utc)
    create_keystore(tmp_path / "old", days=30, now=created)
    code, _, err = _run("check", str(tmp_path / "old"))
    assert code == 2 and len(err) == 1 and "expired on 2020-01-31 00:00 UTC" in err[0], err
    code, _, err = _run("check", str(tmp_path / "none"))
    assert code == 2 and err == [f"tail_keystore: error: keystore {tmp_path / 'none'} does not exist; create one "
                                 "with: tail_keystore create DIR"]
    # The same check, in the API, at a chosen instant: valid in its 30 days, not after.
    check_keystore(tmp_path / "old", ["/tail_rig/plant"], now=created + datetime.timedelta(days=29))
    with pytest.raises(KeystoreError, match="expired"):
        check_keystore(tmp_path / "old", ["/tail_rig/plant"], now=created + datetime.timedelta(days=31))
