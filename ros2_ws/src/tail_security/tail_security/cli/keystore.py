"""tail_keystore: create, check and list the rig's DDS-Security keystore (the SROS2 layout).

::

    tail_keystore create DIR [--domain-id N] [--days D]   a CA, every enclave of the rig, signed documents
    tail_keystore check DIR [--enclave PATH ...]          the keystore and the enclaves (default: all of the rig's);
                                                          with openssl on the PATH also the documents' signatures
    tail_keystore list DIR                                the enclaves it holds

A bad keystore, domain id or enclave is one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import os
import sys

from tail_common.access_policy import ENCLAVES
from tail_common.security import KeystoreError, check_keystore, enclave_dir, keystore_enclaves, security_support

from ..keystore import DEFAULT_DAYS, create_keystore, verify_smime

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tail_keystore", description="The rig's DDS-Security keystore.")
    verbs = parser.add_subparsers(dest="verb", required=True)
    create = verbs.add_parser("create", help="create a keystore with every enclave of the rig")
    create.add_argument("keystore", help="directory to create (must not exist or be empty)")
    create.add_argument("--domain-id", type=int, default=None,
                        help="DDS domain of the governance and permissions (default: ROS_DOMAIN_ID, else 0)")
    create.add_argument("--days", type=int, default=DEFAULT_DAYS, help=f"validity in days (default {DEFAULT_DAYS})")
    check = verbs.add_parser("check", help="check a keystore and its enclaves")
    check.add_argument("keystore")
    check.add_argument("--enclave", action="append", default=None,
                       help="an enclave to check (repeatable; default: every enclave of the rig)")
    listing = verbs.add_parser("list", help="list the enclaves of a keystore")
    listing.add_argument("keystore")
    return parser


def _domain_id(value: int | None) -> int:
    if value is not None:
        return value
    text = os.environ.get("ROS_DOMAIN_ID", "") or "0"
    try:
        return int(text)
    except ValueError:
        raise KeystoreError(f"ROS_DOMAIN_ID = {text!r} is not a domain id; give --domain-id N") from None


def _verify_documents(keystore, enclaves) -> str:
    """Verify the governance and each enclave's permissions against the permissions CA (openssl); what was done."""
    ca = keystore / "public" / "permissions_ca.cert.pem"
    documents = [keystore / "enclaves" / "governance.p7s"] + [enclave_dir(keystore, e) / "permissions.p7s"
                                                              for e in enclaves]
    try:
        for document in documents:
            verify_smime(document, ca)
    except FileNotFoundError:
        return "signatures not verified: no openssl on the PATH"
    return f"{len(documents)} signed documents verified with openssl"


def main(argv=None) -> None:
    """Entry point of ``tail_keystore`` (module docstring)."""
    args = _parser().parse_args(argv)
    try:
        if args.verb == "create":
            path = create_keystore(args.keystore, domain_id=_domain_id(args.domain_id), days=args.days)
            print(f"created keystore {path}: {len(ENCLAVES)} enclaves ({', '.join(ENCLAVES)}), valid {args.days} days")
            support = security_support()
            if support.available is False:
                print(f"note: {support.reason}")
        elif args.verb == "check":
            enclaves = args.enclave or list(ENCLAVES)
            path = check_keystore(args.keystore, enclaves)
            print(f"keystore {path}: ok ({len(enclaves)} enclaves checked; {_verify_documents(path, enclaves)})")
        else:
            check_keystore(args.keystore)
            print("\n".join(keystore_enclaves(args.keystore)))
    except KeystoreError as err:
        print(f"tail_keystore: error: {err}", file=sys.stderr)
        raise SystemExit(2)


if __name__ == "__main__":
    main()
