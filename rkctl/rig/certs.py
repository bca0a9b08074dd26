"""Self-signed application certificates for Basic256Sha256 (tests and first set-ups; a plant's own PKI for real use).

``python -m rkctl.rig.certs DIR`` writes ``server-cert.der``/``server-key.pem``
(application URI ``urn:rkctl:plant-server``) and ``client-cert.der``/``client-key.pem``
(``urn:rkctl:connect``) into DIR. Built on asyncua's helpers (``asyncua.crypto.cert_gen``).
"""

from __future__ import annotations

import socket
import sys
from pathlib import Path

__all__ = ["make_certificate", "make_pair", "SERVER_URI", "CLIENT_URI"]

#: Application URIs of the plant-server and of rkctl connect (a certificate must name its application's URI).
SERVER_URI = "urn:rkctl:plant-server"
CLIENT_URI = "urn:rkctl:connect"


def make_certificate(cert: str | Path, key: str | Path, uri: str, *, server: bool, days: int = 30) -> tuple[Path, Path]:
    """Write a self-signed certificate (DER) and its RSA-2048 private key (PEM).

    Parameters
    ----------
    cert, key : path
        Where to write them (the key file readable by its owner only).
    uri : str
        The application URI (subject alternative name; also the common name).
    server : bool
        Server authentication (True) or client authentication (False) usage.
    days : int
        Validity [days].
    """
    from asyncua.crypto.cert_gen import dump_private_key_as_pem, generate_private_key, generate_self_signed_app_certificate
    from cryptography import x509
    from cryptography.hazmat.primitives.serialization import Encoding
    from cryptography.x509.oid import ExtendedKeyUsageOID

    pk = generate_private_key()
    host = socket.gethostname()
    names = [x509.UniformResourceIdentifier(uri), x509.DNSName(host), x509.DNSName("localhost")]
    use = [ExtendedKeyUsageOID.SERVER_AUTH if server else ExtendedKeyUsageOID.CLIENT_AUTH]
    c = generate_self_signed_app_certificate(pk, uri, {"organizationName": "rkctl"}, names, extended=use, days=days)
    cert, key = Path(cert), Path(key)
    cert.write_bytes(c.public_bytes(Encoding.DER))
    key.touch(mode=0o600)
    key.write_bytes(dump_private_key_as_pem(pk))
    return cert, key


def make_pair(folder: str | Path) -> dict[str, Path]:
    """Server and client certificates and keys in ``folder`` (created).

    Parameters
    ----------
    folder : path
        Output folder.
    """
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    sc, sk = make_certificate(d / "server-cert.der", d / "server-key.pem", SERVER_URI, server=True)
    cc, ck = make_certificate(d / "client-cert.der", d / "client-key.pem", CLIENT_URI, server=False)
    return {"server_cert": sc, "server_key": sk, "client_cert": cc, "client_key": ck}


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print("usage: python -m rkctl.rig.certs DIR", file=sys.stderr)
        sys.exit(2)
    for name, path in make_pair(sys.argv[1]).items():
        print(f"{name}: {path}")
