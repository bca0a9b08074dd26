"""One client session with the server and the nodes it resolved (used only inside the helper thread's loop).

:class:`Session` opens a connection (security, user, the server's certificate
pinned for reconnects), resolves the mapping's node ids against the server's
namespace array and checks that every node exists, then serves a sample's
requests: one Read of every value, one Write of the command (and, lockstep, the
Step call). A failure that retrying will not fix (credentials, security, layout)
is :class:`Fatal`; :func:`connect_error` sorts the rest.
"""

from __future__ import annotations

import asyncio
import contextlib
from pathlib import Path
from typing import Any, Sequence

from rkctl.model.manifest import Manifest
from rkctl.rig.mapping import NodeMap, NodeRef, signal_units
from rkctl.rig.node_checks import NodeCheck, NodeType, check_nodes
from rkctl.rig.options import Security
from rkctl.rig.protocol import OWNER, is_loopback, parse_endpoint, status_name, token_path, utc_seconds

__all__ = ["Session", "Fatal", "connect_error", "certificate_uri"]


class Fatal(Exception):
    """A connection attempt that retrying will not fix (credentials, security, layout)."""


class Session:
    """One asyncua client session and the resolved nodes (used only inside the helper thread's loop)."""

    def __init__(self, url: str, manifest: Manifest, mapping: NodeMap, security: Security, io_timeout: float):
        self.url, self.manifest, self.mapping, self.security, self.io_timeout = url, manifest, mapping, security, io_timeout
        self.client: Any = None
        self.pinned: bytes | None = None
        self.info: dict[str, Any] = {}
        self.read_ids: list[Any] = []
        self.read_refs: list[NodeRef | None] = []
        self.slices: dict[str, slice] = {}
        self.input_ids: list[Any] = []
        self.input_types: list[NodeType | None] = []
        self.read_types: list[NodeType | None] = []
        self.step_ids: tuple[Any, Any] | None = None
        self.reset_ids: tuple[Any, Any] | None = None
        self.sample_index: int | None = None
        self.server_start: float | None = None
        self.user: str | None = None

    async def open(self) -> None:
        from asyncua import Client, ua
        from asyncua.crypto import security_policies

        sec = self.security
        client = Client(self.url, timeout=self.io_timeout, watchdog_intervall=5.0)
        client.name = client.description = "rkctl connect"
        client.application_uri = "urn:rkctl:connect"
        user, password = (sec.user, sec.password) if sec.user else (None, None)
        token = self.owner_token() if not sec.user else None
        if token is not None:
            user, password = OWNER, token
        self.user = user
        if user:
            client.set_user(user)
            client.set_password(password or "")
        try:
            if sec.mode == "encrypt":
                client.application_uri = certificate_uri(sec.certificate) or client.application_uri
                server_cert: Any = self.pinned if self.pinned is not None else sec.server_certificate
                await client.set_security(security_policies.SecurityPolicyBasic256Sha256, sec.certificate, sec.private_key,
                                          server_certificate=server_cert, mode=ua.MessageSecurityMode.SignAndEncrypt)
            await client.connect()
        except BaseException as exc:
            with contextlib.suppress(Exception):
                client.disconnect_socket()
            raise connect_error(exc, self.url, sec) from None
        self.client = client
        try:
            if sec.mode == "encrypt" and self.pinned is None:
                peer = client.security_policy.peer_certificate
                self.pinned = bytes(peer) if peer else None
            await self._resolve()
            self.server_start = await self._start_time()
        except BaseException:
            await self.close()
            raise

    async def _resolve(self) -> None:
        from asyncua import ua

        c, m, man = self.client, self.mapping, self.manifest
        uris = list(await c.get_namespace_array())

        def nid(text: str, what: str) -> Any:
            head, sep, rest = text.partition(";")
            if head.startswith("nsu="):
                uri, ident = head[4:], rest
            elif head.startswith("ns="):
                return ua.NodeId.from_string(text)
            else:
                uri, ident = m.namespace, text
            if uri is None:
                return ua.NodeId.from_string(f"ns=0;{ident}")
            if uri not in uris:
                if m.source == "plant-server layout":
                    raise Fatal(f"{self.url} has no namespace {uri}: it is not an rkctl plant-server serving '{man.model}' "
                                 "(for a real server's own node ids give OpcUaPlant.mapping)")
                raise Fatal(f"{m.source}: {what}: namespace {uri} is not on the server at {self.url}")
            return ua.NodeId.from_string(f"ns={uris.index(uri)};{ident}")

        rig = {k: nid(r.node, f"rig.{k}") for k, r in m.rig.items()}
        if rig:
            dvs = await c.uaclient.read_attributes(list(rig.values()), ua.AttributeIds.Value)
            self.info = {k: (dv.Value.Value if dv.StatusCode.is_good() and dv.Value is not None else None) for k, dv in zip(rig, dvs)}
            if self.info.get("model") not in (None, man.model):
                raise Fatal(f"{self.url} serves plant '{self.info['model']}', not '{man.model}' (OpcUaPlant.manifest)")
            ts = self.info.get("Ts")
            if isinstance(ts, float) and abs(ts - man.Ts) > 1e-12 * max(1.0, man.Ts):
                raise Fatal(f"{self.url}: the server's sample time is {ts:g} s, the model's {man.Ts:g} s")
        ids, refs, slices, checks = [], [], {}, []
        for group in ("measurements", "outputs", "states", "measurements_true", "theta"):
            start = len(ids)
            for (name, unit), ref in zip(signal_units(man, group), m.nodes(group)):
                if ref is not None:
                    ids.append(nid(ref.node, f"{group}.{name}"))
                    refs.append(ref)
                    checks.append(NodeCheck(f"{group}.{name}", ids[-1], ref, unit))
            slices[group] = slice(start, len(ids))
        self.sample_index = None
        if m.sample is not None:
            self.sample_index = len(ids)
            ids.append(nid(m.sample.node, "sample"))
            refs.append(m.sample)
            checks.append(NodeCheck("sample", ids[-1], m.sample, None, integer=True))
        self.read_ids, self.read_refs, self.slices = ids, refs, slices
        inputs = [(s, r) for s, r in zip(man.signals("inputs"), m.nodes("inputs")) if r is not None]
        self.input_ids = [nid(r.node, f"inputs.{s.name}") for s, r in inputs]
        checks += [NodeCheck(f"inputs.{s.name}", i, r, s.unit, write=True) for (s, r), i in zip(inputs, self.input_ids)]
        problems, types = await check_nodes(c, checks, m.source)
        if problems:
            raise Fatal("\n".join(f"{self.url}: {p}" for p in problems))
        self.read_types, self.input_types = types[: len(ids)], types[len(ids):]
        lockstep_step = m.step
        if lockstep_step is not None:
            self.step_ids = (nid(lockstep_step.object, "step.object"), nid(lockstep_step.method, "step.method"))
        if m.reset is not None:
            self.reset_ids = (nid(m.reset.object, "reset.object"), nid(m.reset.method, "reset.method"))

    async def _start_time(self) -> float | None:
        """The server's ``ServerStatus.StartTime`` [UTC s since the epoch], None if it does not say."""
        from asyncua import ua

        dv = (await self.client.uaclient.read_attributes([ua.NodeId(ua.ObjectIds.Server_ServerStatus_StartTime)], ua.AttributeIds.Value))[0]
        if dv.StatusCode is not None and not dv.StatusCode.is_good():
            return None
        return utc_seconds(dv.Value.Value) if dv.Value is not None and dv.Value.Value is not None else None

    async def read(self) -> list[Any]:
        from asyncua import ua

        return await self.client.uaclient.read_attributes(self.read_ids, ua.AttributeIds.Value)

    async def read_inputs(self) -> list[Any]:
        from asyncua import ua

        return await self.client.uaclient.read_attributes(self.input_ids, ua.AttributeIds.Value)

    def quantisation(self, nm: int) -> list[float | None]:
        """Each of the ``nm`` measurements' resolution [signal unit]: the mapping's quantum or 1 server unit of an integer tag."""
        types = iter(self.read_types[self.slices["measurements"]]) if "measurements" in self.slices else iter(())
        out: list[float | None] = []
        for ref in self.mapping.nodes("measurements") or [None] * nm:
            t = next(types) if ref is not None else None
            q = ref.quantum if ref is not None and ref.quantum is not None else (1.0 if t is not None and t.integer else None)
            out.append(abs(ref.scale) * q if q is not None and ref is not None else None)
        return out

    def owner_token(self) -> str | None:
        """The plant-server's owner token, where this client can read it (``Security.token_file``, else the loopback default)."""
        path = self.security.token_file
        if path is None:
            host, _ = parse_endpoint(self.url)
            path = str(token_path(self.url)) if is_loopback(host) else None
        if path is None:
            return None
        try:
            return Path(path).read_text().strip() or None
        except OSError:
            return None

    async def write(self, raw: Sequence[float], step: bool) -> int | None:
        from asyncua import ua

        dvs = [ua.DataValue(t.variant(v) if t is not None else ua.Variant(float(v), ua.VariantType.Double)) for v, t in zip(raw, self.input_types)]
        try:
            results = await self.client.uaclient.write_attributes(self.input_ids, dvs, ua.AttributeIds.Value)
        except ua.UaStatusCodeError as exc:  # the whole Write refused: not a connection problem
            raise Fatal(self._refused("the command", exc)) from None
        for i, r in enumerate(results):
            if not r.is_good():
                raise Fatal(f"{self.url}: the server refused the command for input "
                             f"{self.manifest.signals('inputs')[i].name} ({self.input_ids[i].to_string()}): {r.name}")
        if step:
            return int(await self._call(self.step_ids))
        return None

    def _refused(self, what: str, exc: BaseException) -> str:
        name = status_name(exc)
        hint = ""
        if name == "BadUserAccessDenied":
            hint = (f": session {self.user or 'anonymous'!r} may only read (a plant-server lets the run's owner write, through its token "
                    "file, or a user: Security.user)")
        elif name == "BadOutOfRange":
            hint = ": a value outside the input's range (check the mapping's scale and unit)"
        return f"{self.url} refused {what} ({name}){hint}"

    async def _call(self, ids: tuple[Any, Any] | None) -> Any:
        from asyncua import ua

        assert ids is not None
        req = ua.CallMethodRequest()
        req.ObjectId, req.MethodId = ids
        try:
            res = (await self.client.uaclient.call([req]))[0]
        except ua.UaStatusCodeError as exc:
            raise Fatal(self._refused(f"the call of {ids[1].to_string()}", exc)) from None
        if not res.StatusCode.is_good():
            raise Fatal(f"{self.url}: method {ids[1].to_string()} failed: {res.StatusCode.name}")
        return res.OutputArguments[0].Value if res.OutputArguments else None

    async def reset(self) -> None:
        if self.reset_ids is None:
            raise Fatal(f"{self.url}: RigOptions.reset needs an rkctl plant-server (rig.Reset)")
        await self._call(self.reset_ids)

    async def close(self, polite: bool = True) -> None:
        """Close the session (``polite``: ask the server first, at most 2 s), then the socket."""
        c, self.client = self.client, None
        if c is not None and polite:
            with contextlib.suppress(BaseException):
                await asyncio.wait_for(c.disconnect(), 2.0)
        if c is not None:
            with contextlib.suppress(BaseException):
                c.disconnect_socket()


def certificate_uri(path: str | None) -> str | None:
    """The URI in a certificate's subject alternative names (the application URI it was issued for)."""
    if not path:
        return None
    from cryptography import x509

    data = open(path, "rb").read()
    try:
        cert = x509.load_pem_x509_certificate(data) if b"-----BEGIN" in data else x509.load_der_x509_certificate(data)
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        uris = san.get_values_for_type(x509.UniformResourceIdentifier)
    except Exception:
        return None
    return uris[0] if uris else None


def connect_error(exc: BaseException, url: str, sec: Security) -> BaseException:
    """A connection failure as :class:`Fatal` (retrying will not help) or a plain error (retry)."""
    if isinstance(exc, (Fatal, KeyboardInterrupt, SystemExit, asyncio.CancelledError)):
        return exc
    name = status_name(exc)
    text = " ".join(str(exc).split())
    if name in ("BadUserAccessDenied", "BadIdentityTokenRejected", "BadIdentityTokenInvalid"):
        who = f"user {sec.user!r}" if sec.user else "an anonymous session"
        hint = ": wrong user name or password" if sec.user else ": give Security.user and Security.password"
        return Fatal(f"{url} refused {who} ({name}){hint}")
    if name in ("BadSecurityPolicyRejected", "BadSecurityModeRejected", "BadCertificateInvalid", "BadCertificateUntrusted",
                "BadSecurityChecksFailed", "BadCertificateUriInvalid"):
        return Fatal(f"{url} rejected the secure channel ({name}); check Security.mode, Security.certificate and the server's trust list")
    if "No matching endpoints" in text or "no matching endpoints" in text.lower():
        mode = "Basic256Sha256 Sign & Encrypt" if sec.mode == "encrypt" else "unencrypted"
        return Fatal(f"{url} offers no {mode} endpoint (Security.mode {'none' if sec.mode == 'encrypt' else 'encrypt'}?)")
    if "Server certificate mismatch" in text:
        return Fatal(f"{url} presented another certificate than the pinned one (Security.server_certificate)")
    if isinstance(exc, (ConnectionError, OSError, asyncio.TimeoutError, TimeoutError)):
        return ConnectionError(f"{url}: {text or type(exc).__name__}")
    if name.startswith("Bad"):
        return ConnectionError(f"{url}: {name}")
    return ConnectionError(f"{url}: {type(exc).__name__}: {text}")
