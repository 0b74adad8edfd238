"""Create the rig's DDS-Security keystore in the SROS2 layout (``ros2 security`` users recognise it).

::

    KEYSTORE/
      public/ca.cert.pem                 the CA certificate (identity_ca.cert.pem, permissions_ca.cert.pem: links)
      private/ca.key.pem                 the CA key (identity_ca.key.pem, permissions_ca.key.pem: links), 0600
      enclaves/governance.xml, governance.p7s
      enclaves/tail_rig/<role>/          one per enclave of tail_common.access_policy:
          cert.pem, key.pem              the enclave's identity (subject CN=/tail_rig/<role>), key 0600
          identity_ca.cert.pem, permissions_ca.cert.pem, governance.p7s   links into public/ and enclaves/
          permissions.xml, permissions.p7s

rcl finds an enclave as ``$ROS_SECURITY_KEYSTORE/enclaves/<enclave path>``
and Fast DDS reads the six files rmw_dds_common names (``identity_ca.cert.pem``,
``cert.pem``, ``key.pem``, ``permissions_ca.cert.pem``, ``governance.p7s``,
``permissions.p7s``). Choices, as SROS2 makes them unless said: one CA signs
both the identities and the documents; keys are ECDSA on prime256v1
(DDS-Security's PKI-DH suite); certificates are valid from one day before
creation (machines of a lab whose clocks disagree by hours still accept them)
for ``days`` (default 365 here -- SROS2 takes ten years -- so that a keystore
lost with a laptop stops working within a year); documents are S/MIME
(detached, text) signed with SHA-256 (:func:`verify_smime` checks them with Debian's ``openssl``:
``cryptography`` signs S/MIME but has no verifier). The keys are written unencrypted (DDS
reads them without a pass phrase): who can read ``private/`` and an enclave's
``key.pem`` *is* that enclave (README, Trust model). No code of ros2/sros2 is
used; its layout and documents are followed.
"""

from __future__ import annotations

import datetime
import os
import pathlib
import shutil
import subprocess
from typing import Iterable, Mapping

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.hazmat.primitives.serialization import pkcs7
from cryptography.x509.oid import NameOID

from tail_common.access_policy import ENCLAVES, Enclave
from tail_common.security import KeystoreError, enclave_dir

from .documents import governance_xml, permissions_xml

__all__ = ["create_keystore", "sign_smime", "verify_smime", "CA_NAME", "DEFAULT_DAYS"]

CA_NAME = "tail_rig keystore CA"
DEFAULT_DAYS = 365
#: Certificates start this long before their creation (clock skew between the lab's machines).
BACKDATE = datetime.timedelta(days=1)


def sign_smime(content: bytes, cert: x509.Certificate, key) -> bytes:
    """``content`` signed by ``cert``/``key``: S/MIME, detached, text (what DDS-Security reads)."""
    return (pkcs7.PKCS7SignatureBuilder().set_data(content).add_signer(cert, key, hashes.SHA256())
            .sign(serialization.Encoding.SMIME, [pkcs7.PKCS7Options.Text, pkcs7.PKCS7Options.DetachedSignature]))


def verify_smime(signed: pathlib.Path | str, ca_cert: pathlib.Path | str) -> bytes:
    """The content of S/MIME document ``signed`` once its signature is verified against ``ca_cert`` (openssl).

    KeystoreError when the signature does not verify; FileNotFoundError when
    there is no ``openssl`` on the PATH.
    """
    openssl = shutil.which("openssl")
    if openssl is None:
        raise FileNotFoundError("openssl is not on the PATH (Debian: apt-get install openssl)")
    done = subprocess.run([openssl, "smime", "-verify", "-in", str(signed), "-CAfile", str(ca_cert)],
                          capture_output=True, timeout=30)
    if done.returncode != 0:
        first = (done.stderr.decode(errors="replace").strip().splitlines() or ["no reason given"])[0]
        raise KeystoreError(f"the signature of {signed} does not verify against {ca_cert}: {first}")
    return done.stdout


def _certificate(subject: str, key, issuer: x509.Certificate | None, issuer_key, not_before: datetime.datetime,
                 not_after: datetime.datetime) -> x509.Certificate:
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, subject)])
    builder = (x509.CertificateBuilder().subject_name(name).issuer_name(issuer.subject if issuer else name)
               .public_key(key.public_key()).serial_number(x509.random_serial_number())
               .not_valid_before(not_before).not_valid_after(not_after))
    if issuer is None:
        builder = builder.add_extension(x509.BasicConstraints(ca=True, path_length=1), critical=True)
    else:
        builder = builder.add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=False)
    return builder.sign(issuer_key, hashes.SHA256())


def _write(path: pathlib.Path, data: bytes, private: bool = False) -> None:
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL
    with os.fdopen(os.open(path, flags, 0o600 if private else 0o644), "wb") as f:
        f.write(data)


def _key_pem(key) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _cert_pem(cert: x509.Certificate) -> bytes:
    return cert.public_bytes(serialization.Encoding.PEM)


def _link(target: pathlib.Path, link: pathlib.Path) -> None:
    os.symlink(os.path.relpath(target, link.parent), link)


def create_keystore(keystore: pathlib.Path | str, *, domain_id: int = 0, days: int = DEFAULT_DAYS,
                    enclaves: Mapping[str, Enclave] | Iterable[Enclave] = ENCLAVES,
                    now: datetime.datetime | None = None) -> pathlib.Path:
    """Create the rig's keystore in ``keystore`` (a new directory; module docstring). Returns its path.

    Parameters
    ----------
    keystore : directory to create; it must not exist or be empty (nothing is overwritten)
    domain_id : the DDS domain the governance and the permissions are for (ROS_DOMAIN_ID)
    days : validity of the certificates and permissions from now, days
    enclaves : the enclaves to create (default: every enclave of the rig's policy)
    now : the creation time (UTC; default: the clock)
    """
    keystore = pathlib.Path(keystore)
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) or not 0 <= domain_id <= 232:
        raise KeystoreError(f"domain_id = {domain_id!r} must be a DDS domain id 0..232 (ROS_DOMAIN_ID)")
    if isinstance(days, bool) or not isinstance(days, int) or not 1 <= days <= 36500:
        raise KeystoreError(f"days = {days!r} must be a whole number of days, 1..36500")
    if keystore.exists() and (not keystore.is_dir() or any(keystore.iterdir())):
        raise KeystoreError(f"{keystore} exists and is not an empty directory; give a new keystore directory "
                            "(nothing was overwritten)")
    enclaves = list(enclaves.values() if isinstance(enclaves, Mapping) else enclaves)
    now = (now or datetime.datetime.now(datetime.timezone.utc)).astimezone(datetime.timezone.utc)
    not_before, not_after = now - BACKDATE, now + datetime.timedelta(days=days)

    public, private, root = keystore / "public", keystore / "private", keystore / "enclaves"
    for d in (keystore, public, root):
        d.mkdir(parents=True, exist_ok=True)
    private.mkdir(mode=0o700)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = _certificate(CA_NAME, ca_key, None, ca_key, not_before, not_after)
    _write(public / "ca.cert.pem", _cert_pem(ca))
    _write(private / "ca.key.pem", _key_pem(ca_key), private=True)
    for role in ("identity_ca", "permissions_ca"):
        _link(public / "ca.cert.pem", public / f"{role}.cert.pem")
        _link(private / "ca.key.pem", private / f"{role}.key.pem")
    governance = governance_xml(domain_id)
    _write(root / "governance.xml", governance)
    _write(root / "governance.p7s", sign_smime(governance, ca, ca_key))

    for enclave in enclaves:
        d = enclave_dir(keystore, enclave.path)
        d.mkdir(parents=True)
        key = ec.generate_private_key(ec.SECP256R1())
        _write(d / "key.pem", _key_pem(key), private=True)
        _write(d / "cert.pem", _cert_pem(_certificate(enclave.path, key, ca, ca_key, not_before, not_after)))
        for role in ("identity_ca", "permissions_ca"):
            _link(public / f"{role}.cert.pem", d / f"{role}.cert.pem")
        _link(root / "governance.p7s", d / "governance.p7s")
        permissions = permissions_xml(enclave, domain_id, not_before, not_after)
        _write(d / "permissions.xml", permissions)
        _write(d / "permissions.p7s", sign_smime(permissions, ca, ca_key))
    return keystore
