"""A handshake shim in front of foxglove-sdk's WebSocket server, for clients of the legacy subprotocol.

foxglove-sdk (0.30) accepts only the subprotocols ``foxglove.sdk.v1`` (and ``foxglove.sdk.v1.1``) and
answers any other offer with HTTP 400; it has no option to add one. Lichtblick and Foxglove clients
before the rename offer only ``foxglove.websocket.v1``, the same protocol under its former name (Foxglove
keeps the two identical, https://github.com/orgs/foxglove/discussions/1131). So the live view listens
here and relays every connection, byte for byte, to the SDK's server on a loopback port; only the
HTTP upgrade of a client that offers ``foxglove.websocket.v1`` and no ``foxglove.sdk.v1`` is rewritten:
the request offers ``foxglove.sdk.v1`` to the SDK, and the SDK's answer names ``foxglove.websocket.v1``
back to the client (a client drops a connection whose answer names a subprotocol it did not offer).
``Sec-WebSocket-Accept`` depends only on the key, so it stays valid. Every other handshake passes
unchanged (the SDK still refuses offers of neither name).

:func:`rewrite_request` and :func:`rewrite_response` are the whole rule (no IO); :class:`HandshakeShim`
is the relay: at most ``max_clients`` connections, a handshake within ``handshake_timeout`` and
``MAX_HEAD`` bytes, every wait bounded so that :meth:`HandshakeShim.stop` returns within a second.
"""

from __future__ import annotations

import select
import socket
import threading

LEGACY = "foxglove.websocket.v1"
CURRENT = "foxglove.sdk.v1"
MAX_HEAD = 16 * 1024  # [bytes] an HTTP upgrade request or answer, headers included
RELAY_TIMEOUT = 10.0  # [s]
_HEADER = b"sec-websocket-protocol"
_END = b"\r\n\r\n"


def _offers(head: bytes) -> list[str]:
    """The subprotocols offered in an HTTP head (every ``Sec-WebSocket-Protocol`` line, in order)."""
    out: list[str] = []
    for line in head.split(b"\r\n")[1:]:
        name, sep, value = line.partition(b":")
        if sep and name.strip().lower() == _HEADER:
            out += [v.strip() for v in value.decode("latin-1").split(",") if v.strip()]
    return out


def rewrite_request(head: bytes) -> tuple[bytes, bool]:
    """``(head, legacy)``: the client's upgrade request as the SDK must see it, and whether the
    client spoke only the legacy name (its answer then needs :func:`rewrite_response`)."""
    offers = _offers(head)
    if LEGACY not in offers or any(o.startswith(CURRENT) for o in offers):
        return head, False
    lines = [ln for ln in head[: -len(_END)].split(b"\r\n")
             if ln.partition(b":")[0].strip().lower() != _HEADER]
    lines.append(f"Sec-WebSocket-Protocol: {CURRENT}".encode())
    return b"\r\n".join(lines) + _END, True


def rewrite_response(head: bytes) -> bytes:
    """The SDK's answer with its ``foxglove.sdk.v1`` subprotocol named ``foxglove.websocket.v1``."""
    lines = []
    for line in head[: -len(_END)].split(b"\r\n"):
        name, sep, value = line.partition(b":")
        if sep and name.strip().lower() == _HEADER and value.strip() == CURRENT.encode():
            line = f"Sec-WebSocket-Protocol: {LEGACY}".encode()
        lines.append(line)
    return b"\r\n".join(lines) + _END


def _read_head(sock: socket.socket, deadline_s: float) -> tuple[bytes, bytes]:
    """``(head, rest)``: an HTTP head up to its blank line, and whatever followed it."""
    sock.settimeout(deadline_s)
    buf = b""
    while _END not in buf:
        if len(buf) > MAX_HEAD:
            raise OSError(f"HTTP head longer than {MAX_HEAD} bytes")
        chunk = sock.recv(4096)
        if not chunk:
            raise OSError("connection closed during the handshake")
        buf += chunk
    i = buf.index(_END) + len(_END)
    return buf[:i], buf[i:]


class HandshakeShim:
    """Listens on ``(host, port)`` (0: any free, see :attr:`port`) and relays to the SDK's server at
    ``127.0.0.1:upstream_port``."""

    def __init__(self, host: str, port: int, upstream_port: int, *, max_clients: int = 16,
                 handshake_timeout: float = 5.0) -> None:
        self._upstream = ("127.0.0.1", upstream_port)
        self._timeout = handshake_timeout
        self._slots = threading.BoundedSemaphore(max_clients)
        self._stop = threading.Event()
        self._listener = socket.create_server((host, port))
        self._listener.settimeout(0.2)
        self.port: int = self._listener.getsockname()[1]
        self._threads: list[threading.Thread] = []
        self._accepter = threading.Thread(target=self._accept, name="foxglove-shim", daemon=True)
        self._accepter.start()

    def stop(self) -> None:
        self._stop.set()
        self._accepter.join(timeout=2.0)
        for t in self._threads:
            t.join(timeout=2.0)
        self._listener.close()

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                client, _ = self._listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            if not self._slots.acquire(blocking=False):
                client.close()  # too many viewers
                continue
            self._threads = [t for t in self._threads if t.is_alive()]
            t = threading.Thread(target=self._serve, args=(client,), name="foxglove-shim-client",
                                 daemon=True)
            self._threads.append(t)
            t.start()

    def _serve(self, client: socket.socket) -> None:
        try:
            with client, socket.create_connection(self._upstream, timeout=self._timeout) as up:
                head, rest = _read_head(client, self._timeout)
                head, legacy = rewrite_request(head)
                up.sendall(head + rest)
                head, rest = _read_head(up, self._timeout)
                client.sendall((rewrite_response(head) if legacy else head) + rest)
                self._relay(client, up)
        except OSError:
            pass  # the peer went away or broke the handshake: its connection ends, others go on
        finally:
            self._slots.release()

    def _relay(self, a: socket.socket, b: socket.socket) -> None:
        peer = {a: b, b: a}
        for s in peer:
            s.settimeout(RELAY_TIMEOUT)  # a send that blocks this long drops the connection
        while not self._stop.is_set():
            ready, _, _ = select.select([a, b], [], [], 0.2)
            for s in ready:
                data = s.recv(65536)
                if not data:
                    return
                peer[s].sendall(data)
