"""A TCP front that lets a WebSocket server answer to an older name of its subprotocol.

foxglove-sdk's server (every release, 0.1 to 0.30: ``rust/foxglove/src/websocket/
handshake.rs``) accepts only clients that offer the subprotocol ``foxglove.sdk.v1`` and
refuses the others with HTTP 400; Foxglove states that this is the Foxglove WebSocket
protocol ``foxglove.websocket.v1`` under a new name (same messages, same frames), and the
SDK has no option to accept the old name. :class:`SubprotocolAlias` listens on the public
address and relays every connection byte for byte to the SDK's server on the loopback; it
changes one thing, the subprotocol of the opening handshake:

* a client that offers a server name (e.g. ``foxglove.sdk.v1``) is relayed unchanged;
* a client that offers none of them but an alias (``foxglove.websocket.v1``) has its
  ``Sec-WebSocket-Protocol`` request header replaced by the server name, and the server's
  ``101 Switching Protocols`` answer has the alias put back, so the client is answered with
  the subprotocol it asked for (RFC 6455 §4.2.2: one of the client's own; the
  ``Sec-WebSocket-Accept`` proof depends only on the key, which is relayed untouched);
* any other client is relayed unchanged and the server refuses it, as it would directly.

Everything after the handshake (the protocol's JSON and binary frames) is relayed as it is:
the protocol is spoken by the SDK alone. The front runs an asyncio loop on one daemon thread.
It reads the server's side of every connection at once and queues at most
``max_client_bytes`` for a client: one that does not read is dropped, so neither the front
nor the server holds more than that for it.
"""

import asyncio
import threading

__all__ = ["SubprotocolAlias", "FOXGLOVE_ALIASES", "rewrite_request", "rewrite_response"]

FOXGLOVE_ALIASES = {"foxglove.websocket.v1": "foxglove.sdk.v1"}
"""Alias → the name foxglove-sdk's server accepts."""

_HEAD_LIMIT = 65536     # bytes: the longest opening handshake accepted (browsers send < 4 kB)
_CHUNK = 65536          # bytes per read when relaying
_HEADER = b"sec-websocket-protocol"
#: bytes queued for one client at most: a client that does not read is dropped beyond
MAX_CLIENT_BYTES = 8 << 20


def _split_head(head):
    """Return the request/status line and the header lines of an HTTP head (bytes)."""
    lines = head.split(b"\r\n")
    return lines[0], [ln for ln in lines[1:] if ln]


def _offered(lines):
    """Return the subprotocols offered by ``Sec-WebSocket-Protocol`` lines, in order."""
    out = []
    for ln in lines:
        name, _, value = ln.partition(b":")
        if name.strip().lower() == _HEADER:
            out.extend(t.strip().decode("latin-1") for t in value.split(b",") if t.strip())
    return out


def rewrite_request(head, aliases):
    """Rename an alias offered in an opening handshake to the server's name.

    Parameters
    ----------
    head : bytes
        The client's request head, up to and excluding the blank line.
    aliases : dict of str to str
        Alias → server name.

    Returns
    -------
    head : bytes
        The head to send to the server (``head`` itself unless rewritten).
    alias : str or None
        The alias to put back into the answer, or None (relayed unchanged: the client
        offers a server name already, or no alias).
    """
    first, lines = _split_head(head)
    offered = _offered(lines)
    if any(t in aliases.values() for t in offered):
        return head, None
    alias = next((t for t in offered if t in aliases), None)
    if alias is None:
        return head, None
    kept = [ln for ln in lines if ln.partition(b":")[0].strip().lower() != _HEADER]
    kept.append(b"Sec-WebSocket-Protocol: " + aliases[alias].encode("latin-1"))
    return b"\r\n".join([first, *kept]), alias


def rewrite_response(head, alias, server_name):
    """Put ``alias`` back into the server's ``101`` answer that names ``server_name``.

    Returns ``head`` unchanged if it is not a 101 answer selecting ``server_name``.
    """
    first, lines = _split_head(head)
    if len(first.split()) < 2 or first.split()[1] != b"101":
        return head
    out = []
    for ln in lines:
        name, _, value = ln.partition(b":")
        if name.strip().lower() == _HEADER and value.strip() == server_name.encode("latin-1"):
            ln = name + b": " + alias.encode("latin-1")
        out.append(ln)
    return b"\r\n".join([first, *out])


async def _read_head(reader):
    """Read an HTTP head; return ``(head, rest)`` (bytes after the blank line), or None."""
    buf = b""
    while b"\r\n\r\n" not in buf:
        if len(buf) > _HEAD_LIMIT:
            return None
        data = await reader.read(_CHUNK)
        if not data:
            return None
        buf += data
    head, _, rest = buf.partition(b"\r\n\r\n")
    return head, rest


async def _pipe(reader, writer, max_buffer=None):
    """Copy ``reader`` to ``writer`` until end of stream, then close ``writer``.

    ``max_buffer`` None: wait for ``writer`` to drain (back-pressure). Else keep reading
    and queue at most ``max_buffer`` bytes for ``writer``: when a slow reader lets more
    pile up, return "overflow" (the caller drops that client), else None.
    """
    try:
        while data := await reader.read(_CHUNK):
            writer.write(data)
            if max_buffer is None:
                await writer.drain()
            elif writer.transport.get_write_buffer_size() > max_buffer:
                return "overflow"
    except (ConnectionError, OSError):
        pass
    finally:
        writer.close()
    return None


class SubprotocolAlias:
    """Listen on ``host:port`` and relay to ``backend_port`` on the loopback (see module).

    Parameters
    ----------
    backend_port : int
        Port of the WebSocket server (on ``backend_host``).
    host : str
        Address to bind.
    port : int
        Port to bind (0: any free port, then read :attr:`port`).
    aliases : dict of str to str
        Alias → server name (default :data:`FOXGLOVE_ALIASES`).
    backend_host : str

    Attributes
    ----------
    port : int
        The bound port (after :meth:`start`).
    served : dict of str to int
        Connections relayed so far: ``"alias <name>"`` (renamed) or ``"direct"``.
    dropped : int
        Clients dropped because more than ``max_client_bytes`` (default
        :data:`MAX_CLIENT_BYTES`) piled up unread for them.
    """

    def __init__(self, backend_port, host="127.0.0.1", port=0, aliases=None,
                 backend_host="127.0.0.1", max_client_bytes=MAX_CLIENT_BYTES):
        """Bind nothing yet: :meth:`start` does."""
        self.backend = (backend_host, int(backend_port))
        self.host, self.port = host, int(port)
        self.aliases = dict(FOXGLOVE_ALIASES if aliases is None else aliases)
        self.max_client_bytes = int(max_client_bytes)
        self.served = {}
        self.dropped = 0          # clients dropped for not reading
        self._loop = self._server = None
        self._thread = None
        self._tasks = set()

    def start(self):
        """Bind and serve on a daemon thread; return self. Raises OSError if it cannot bind."""
        ready = threading.Event()
        failure = []

        def run():
            loop = asyncio.new_event_loop()
            self._loop = loop
            try:
                self._server = loop.run_until_complete(
                    asyncio.start_server(self._handle, self.host, self.port))
                self.port = self._server.sockets[0].getsockname()[1]
            except OSError as exc:
                failure.append(exc)
                ready.set()
                loop.close()
                return
            ready.set()
            try:
                loop.run_forever()
            finally:
                loop.close()

        self._thread = threading.Thread(target=run, name="ws-subprotocol-alias", daemon=True)
        self._thread.start()
        ready.wait()
        if failure:
            raise failure[0]
        return self

    def stop(self, timeout=5.0):
        """Close the listener and every relayed connection; join the thread."""
        loop = self._loop
        if loop is None or self._thread is None or not self._thread.is_alive():
            return

        async def shutdown():
            self._server.close()
            for t in list(self._tasks):
                t.cancel()
            await asyncio.gather(*self._tasks, return_exceptions=True)
            loop.stop()
        asyncio.run_coroutine_threadsafe(shutdown(), loop)
        self._thread.join(timeout)

    async def _handle(self, c_reader, c_writer):
        task = asyncio.current_task()
        self._tasks.add(task)
        b_writer = None
        try:
            got = await _read_head(c_reader)
            if got is None:
                return
            head, rest = got
            head, alias = rewrite_request(head, self.aliases)
            b_reader, b_writer = await asyncio.open_connection(*self.backend)
            b_writer.write(head + b"\r\n\r\n" + rest)
            await b_writer.drain()
            got = await _read_head(b_reader)
            if got is None:
                return
            answer, rest = got
            if alias is not None:
                answer = rewrite_response(answer, alias, self.aliases[alias])
            key = f"alias {alias}" if alias else "direct"
            self.served[key] = self.served.get(key, 0) + 1
            c_writer.write(answer + b"\r\n\r\n" + rest)
            await c_writer.drain()
            # the server's side is read at once whatever the client does, so the server
            # queues nothing for it; a client that lets max_client_bytes pile up is dropped
            up = asyncio.ensure_future(_pipe(c_reader, b_writer))
            down = await _pipe(b_reader, c_writer, self.max_client_bytes)
            if down == "overflow":
                self.dropped += 1
                up.cancel()
            await asyncio.gather(up, return_exceptions=True)
        except (ConnectionError, OSError):
            pass
        finally:
            self._tasks.discard(task)
            c_writer.close()
            if b_writer is not None:
                b_writer.close()
