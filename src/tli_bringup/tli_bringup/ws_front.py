"""A TCP front for a Foxglove WebSocket server, so that every client of the protocol connects,
whichever of its two names the client offers.

foxglove-sdk's server accepts only the subprotocol ``foxglove.sdk.v1``; a client that offers
only the protocol's first name ``foxglove.websocket.v1`` (the ws-protocol client, Lichtblick,
older Foxglove builds) gets a 400. The two names stand for one wire protocol (Foxglove's
stance in its discussion 1131), so the front, listening on the user's address, reads each
connection's HTTP upgrade request (``max_head`` bytes at most, within ``head_timeout``) and

* if it offers ``foxglove.sdk.v1``: forwards everything unchanged;
* if it offers ``foxglove.websocket.v1`` and not the new name: forwards the request with
  ``Sec-WebSocket-Protocol: foxglove.sdk.v1`` and the server's 101 with the first name back
  (``Sec-WebSocket-Accept`` is computed from the key alone, so the handshake stays valid);
* otherwise: forwards it unchanged, and the server answers with its refusal.

Header names are matched in any case, the protocol list may come in several header lines, as
comma-separated values, or folded over continuation lines.

After the heads it copies bytes both ways, reading from one side only once the other side has
taken what came before (``drain``): a client that stops reading stops the front reading from
the server for it, and what that client cannot take waits in the server's per-client queue,
which drops the oldest messages for it, not in the front. What the front holds per direction
is bounded: its reader's buffer (asyncio stops reading past twice its limit, ``chunk``) and its
writer's (drained below the high-water mark before the next read).

The front answers itself, closes, counts (``counts``) and logs as a warning: a request head
longer than ``max_head`` (431), one that is not an HTTP request (400), a client that has not
sent its head within ``head_timeout`` (408), and a server that cannot be reached (502). A client
that goes away is counted and logged too. One asyncio loop in a thread of its own serves every
connection; ``stop`` closes them all and ends the thread.
"""

from __future__ import annotations

import asyncio
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
import logging
import re
import socket
import threading
from typing import Any

SDK_SUBPROTOCOL = 'foxglove.sdk.v1'
CLASSIC_SUBPROTOCOL = 'foxglove.websocket.v1'
PROTOCOL_HEADER = 'sec-websocket-protocol'
END_OF_HEAD = b'\r\n\r\n'
TOKEN = re.compile(r"^[!#$%&'*+\-.^_`|~0-9A-Za-z]+$")    # an HTTP field name
REQUEST_LINE = re.compile(r'^[A-Z]+ \S+ HTTP/\d\.\d$')
STATUS_LINE = re.compile(r'^HTTP/\d\.\d (\d{3})( .*)?$')
STOP_TIMEOUT = 5.0          # seconds stop() waits for the loop to close everything
LINGER = 5.0                # seconds a closed connection may take to send what it holds


class ServerFailed(Exception):
    """The server did not answer a renamed request with an HTTP head."""


class Refused(Exception):
    """A request the front answers itself (`status`, `reason`) instead of forwarding."""

    def __init__(self, status: int, reason: str, why: str) -> None:
        super().__init__(why)
        self.status, self.reason = status, reason


@dataclass(frozen=True)
class Head:
    """An HTTP message head: its start line and its header fields in order (names as sent,
    values without surrounding white space, continuation lines joined)."""

    start: str
    fields: tuple[tuple[str, str], ...]

    def values(self, name: str) -> list[str]:
        """The comma-separated elements of every field called `name` (in any case)."""
        name = name.lower()
        return [v.strip() for n, value in self.fields if n.lower() == name
                for v in value.split(',') if v.strip()]

    def replace(self, name: str, value: str) -> Head:
        """This head with one field `name: value` where the first field `name` was (or at
        the end) and no other field of that name."""
        fields, done = [], False
        for n, v in self.fields:
            if n.lower() != name.lower():
                fields.append((n, v))
            elif not done:
                fields.append((n, value))
                done = True
        if not done:
            fields.append((name, value))
        return Head(self.start, tuple(fields))

    def encode(self) -> bytes:
        lines = [self.start, *(f'{n}: {v}' for n, v in self.fields)]
        return ('\r\n'.join(lines) + '\r\n\r\n').encode('latin-1')

    def status(self) -> int | None:
        """A response's status code (None for a request)."""
        match = STATUS_LINE.match(self.start)
        return int(match.group(1)) if match else None


def parse_head(data: bytes, start_line: re.Pattern = REQUEST_LINE) -> Head:
    """The head of an HTTP message (`data`: up to and including its blank line); ValueError
    if it is not one."""
    if not data.endswith(END_OF_HEAD):
        raise ValueError('no blank line ends the head')
    lines = data[:-len(END_OF_HEAD)].decode('latin-1').split('\r\n')
    if not start_line.match(lines[0]):
        raise ValueError(f'not an HTTP start line: {lines[0][:80]!r}')
    fields: list[list[str]] = []
    for line in lines[1:]:
        if line[:1] in (' ', '\t'):           # obsolete line folding: continues the value
            if not fields:
                raise ValueError('a continuation line before any header field')
            fields[-1][1] = f'{fields[-1][1]} {line.strip()}'.strip()
            continue
        name, colon, value = line.partition(':')
        if not colon or not TOKEN.match(name):
            raise ValueError(f'not a header field: {line[:80]!r}')
        fields.append([name, value.strip()])
    return Head(lines[0], tuple((n, v) for n, v in fields))


def choose(head: Head) -> str:
    """What the front does with a request: 'sdk' (forward it unchanged), 'classic' (rename
    the protocol both ways) or 'neither' (forward it unchanged; the server refuses it)."""
    offered = head.values(PROTOCOL_HEADER)
    if SDK_SUBPROTOCOL in offered:
        return 'sdk'
    if CLASSIC_SUBPROTOCOL in offered:
        return 'classic'
    return 'neither'


def classic_request(head: Head) -> Head:
    """A request that offered the first name, as the server takes it."""
    return head.replace(PROTOCOL_HEADER, SDK_SUBPROTOCOL)


def classic_response(head: Head) -> Head:
    """The server's answer to it, as its client expects it (unchanged unless a 101 that
    chose the new name)."""
    if head.status() != 101 or head.values(PROTOCOL_HEADER) != [SDK_SUBPROTOCOL]:
        return head
    return head.replace(PROTOCOL_HEADER, CLASSIC_SUBPROTOCOL)


def refusal(status: int, reason: str, why: str) -> bytes:
    body = f'{why}\n'.encode('latin-1', 'replace')
    return (f'HTTP/1.1 {status} {reason}\r\nConnection: close\r\nContent-Type: text/plain\r\n'
            f'Content-Length: {len(body)}\r\n\r\n').encode('latin-1') + body


async def read_head(reader: asyncio.StreamReader, max_head: int) -> tuple[bytes, bytes]:
    """Read up to the end of a message head: (the head, what came after it in the same reads);
    Refused if longer than `max_head`, EOFError if the stream ends first."""
    buffer = bytearray()
    while True:
        searched = max(0, len(buffer) - len(END_OF_HEAD) + 1)
        chunk = await reader.read(max_head + len(END_OF_HEAD))
        if not chunk:
            raise EOFError(f'closed after {len(buffer)} bytes of its head')
        buffer += chunk
        end = buffer.find(END_OF_HEAD, searched)
        if end >= 0 and end + len(END_OF_HEAD) <= max_head:
            end += len(END_OF_HEAD)
            return bytes(buffer[:end]), bytes(buffer[end:])
        if end >= 0 or len(buffer) > max_head:
            raise Refused(431, 'Request Header Fields Too Large',
                          f'request head longer than {max_head} bytes')


class WsFront:
    """The front (see the module docstring) on `host`:`port` (0: any free port) for the
    WebSocket server on `upstream_host`:`upstream_port`."""

    def __init__(self, upstream_port: int, host: str = '127.0.0.1', port: int = 0, *,
                 upstream_host: str = '127.0.0.1', head_timeout: float = 5.0,
                 max_head: int = 16384, chunk: int = 65536, logger: Any = None) -> None:
        self.upstream = (upstream_host, int(upstream_port))
        self.host, self.requested_port = host, int(port)
        self.head_timeout, self.max_head, self.chunk = head_timeout, max_head, chunk
        self.log = logger or logging.getLogger(__name__)   # .debug/.info/.warning(str)
        self.counts: Counter[str] = Counter()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._listener: socket.socket | None = None
        self._connections: set[asyncio.Task] = set()
        self._stopping = False
        # every open socket of the front's connections, from its first moment (before its
        # connection is served) to its last (a closed one still sending what it holds)
        self._transports: set[asyncio.Transport] = set()
        self.port = 0

    # --- the thread ------------------------------------------------------------------------

    def start(self) -> WsFront:
        """Listen (OSError if the address cannot be had) and serve in a thread of its own."""
        sock = _listening_socket(self.host, self.requested_port)
        self.port = sock.getsockname()[1]
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name='ws_front',
                                        daemon=True)
        self._thread.start()
        self._listener = sock
        try:
            self._call(self._start_accepting(sock))
        except BaseException:
            self.stop()
            raise
        return self

    def stop(self) -> None:
        """Close the listening socket and every connection, and end the thread."""
        loop, thread = self._loop, self._thread
        if loop is None or thread is None:
            return
        self._loop = self._thread = None
        try:
            asyncio.run_coroutine_threadsafe(self._close(), loop).result(STOP_TIMEOUT)
        finally:
            loop.call_soon_threadsafe(loop.stop)
            thread.join(STOP_TIMEOUT)
            if not thread.is_alive():
                loop.close()

    def buffered(self) -> int:
        """Bytes the front holds for its connections (its writers' buffers)."""
        return self._call(self._buffered())

    def _call(self, coroutine):
        assert self._loop is not None, 'not started'
        return asyncio.run_coroutine_threadsafe(coroutine, self._loop).result(STOP_TIMEOUT)

    async def _start_accepting(self, sock: socket.socket) -> None:
        asyncio.get_running_loop().add_reader(sock, self._accept, sock)

    def _accept(self, sock: socket.socket) -> None:
        """Accept what is waiting; each connection gets a task that makes its transport.
        (Not asyncio's server, nor sock_accept: both can lose a socket they have accepted when
        they are closed or cancelled at that moment, Python 3.11.)"""
        while True:
            try:
                conn, _ = sock.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as err:            # out of file descriptors, say: keep listening
                self.counts['accept failed'] += 1
                self.log.warning(f'cannot accept a connection: {err}')
                return
            conn.setblocking(False)
            asyncio.get_running_loop().create_task(self._accepted(conn))

    async def _accepted(self, conn: socket.socket) -> None:
        if self._stopping:
            conn.close()
            return
        try:
            await asyncio.get_running_loop().connect_accepted_socket(lambda: _Tracked(
                asyncio.StreamReader(limit=self.chunk), self._transports, self._connection),
                conn)
        except OSError as err:
            conn.close()
            self.counts['vanished'] += 1
            self.log.info(f'a client vanished as it was accepted: {err}')

    async def _open_upstream(self) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
        loop = asyncio.get_running_loop()
        reader = asyncio.StreamReader(limit=self.chunk)
        transport, protocol = await loop.create_connection(
            lambda: _Tracked(reader, self._transports), *self.upstream)
        return reader, asyncio.StreamWriter(transport, protocol, reader, loop)

    async def _close(self) -> None:
        """Stop accepting, end every connection and close every socket, also of a connection
        accepted but not yet served (the loop's task that makes its transport, and the
        connection's task, have not run yet: they run now and see `_stopping`)."""
        self._stopping = True
        if self._listener is not None:
            asyncio.get_running_loop().remove_reader(self._listener)
            self._listener.close()
        this = asyncio.current_task()
        try:
            async with asyncio.timeout(STOP_TIMEOUT / 2):
                while True:
                    for transport in list(self._transports):
                        transport.abort()      # closes the socket in a callback
                    # the loop is the front's: its tasks are connections, accepted sockets
                    # waiting for their transport (left to run: they close at once) and copies
                    others = asyncio.all_tasks() - {this}
                    for task in others & self._connections:
                        task.cancel()
                    if not others and not self._transports:
                        break
                    if others:
                        await asyncio.wait(others, timeout=0.05)
                    else:
                        await asyncio.sleep(0)
        except TimeoutError:
            self.log.warning(f'{len(self._transports)} sockets still open when the front '
                             'stopped')

    async def _buffered(self) -> int:
        return sum(t.get_write_buffer_size() for t in self._transports)

    # --- a connection ------------------------------------------------------------------------

    async def _connection(self, client_in: asyncio.StreamReader,
                          client_out: asyncio.StreamWriter) -> None:
        if self._stopping:
            client_out.transport.abort()
            return
        task = asyncio.current_task()
        self._connections.add(task)
        peer = _name(client_out.get_extra_info('peername'))
        self.counts['connections'] += 1
        server_out = None
        try:
            try:
                async with asyncio.timeout(self.head_timeout):
                    data, rest = await read_head(client_in, self.max_head)
                head = parse_head(data)
            except TimeoutError:
                raise Refused(408, 'Request Timeout',
                              f'no request head within {self.head_timeout:g} s') from None
            except ValueError as err:
                raise Refused(400, 'Bad Request', f'malformed request head: {err}') from None
            kind = choose(head)
            self.counts[kind] += 1
            if kind == 'sdk':
                self.log.debug(f'{peer} offers {SDK_SUBPROTOCOL}')
            elif kind == 'classic':
                data = classic_request(head).encode()
                self.log.info(f'{peer} offers {CLASSIC_SUBPROTOCOL}: served as '
                              f'{SDK_SUBPROTOCOL}')
            elif kind == 'neither':
                self.log.warning(f'{peer} offers neither {SDK_SUBPROTOCOL} nor '
                                 f'{CLASSIC_SUBPROTOCOL} (offered: '
                                 f'{head.values(PROTOCOL_HEADER)}): the server will refuse it')
            try:
                server_in, server_out = await self._open_upstream()
            except OSError as err:
                raise Refused(502, 'Bad Gateway', f'server unreachable: {err}') from None
            server_out.write(data + rest)
            await server_out.drain()
            upward = self._copy(client_in, server_out)
            if kind == 'classic':
                downward = self._copy(server_in, client_out, answer=classic_response)
            else:
                downward = self._copy(server_in, client_out)
            await _both(upward, downward)
        except Refused as refused:
            self.counts[f'refused {refused.status}'] += 1
            self.log.warning(f'refused {peer}: {refused} ({refused.status}; '
                             f'{self.counts[f"refused {refused.status}"]} so far)')
            client_out.write(refusal(refused.status, refused.reason, str(refused)))
            await _quietly(client_out.drain())
        except EOFError as err:
            self.counts['closed before its head'] += 1
            self.log.info(f'{peer} {err}')
        except ServerFailed as err:
            self.counts['bad server answer'] += 1
            self.log.warning(f'dropped {peer}: {err}')
        except (ConnectionError, OSError) as err:
            self.counts['vanished'] += 1
            self.log.info(f'{peer} vanished: {err}')
        except asyncio.CancelledError:
            # stop() ends the connection; a cancelled handler would be reported as an error
            # by asyncio's stream server (Python 3.11)
            self.counts['ended by stop'] += 1
        finally:
            for stream in (client_out, server_out):
                if stream is not None:
                    stream.close()     # after sending what it holds, or LINGER seconds
                    asyncio.get_running_loop().call_later(LINGER, stream.transport.abort)
            self._connections.discard(task)

    async def _copy(self, source: asyncio.StreamReader, sink: asyncio.StreamWriter,
                    answer=None) -> None:
        """Copy until `source` ends, then end `sink`'s side (`answer`: rewrites the head
        that comes first)."""
        if answer is not None:
            try:
                async with asyncio.timeout(self.head_timeout):
                    data, rest = await read_head(source, self.max_head)
                data = answer(parse_head(data, STATUS_LINE)).encode()
            except (TimeoutError, ValueError, Refused, EOFError) as err:
                raise ServerFailed(f'the server answered no valid head: {err!r}') from None
            sink.write(data + rest)
            await sink.drain()
        while data := await source.read(self.chunk):
            sink.write(data)
            await sink.drain()
        if sink.can_write_eof() and not sink.is_closing():
            sink.write_eof()


class _Tracked(asyncio.StreamReaderProtocol):
    """A stream's protocol that keeps its transport in `transports` while it is open."""

    def __init__(self, reader: asyncio.StreamReader, transports: set, connected=None) -> None:
        super().__init__(reader, connected)
        self._transports = transports
        self._tracked: asyncio.BaseTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._tracked = transport
        self._transports.add(transport)
        super().connection_made(transport)

    def connection_lost(self, exc: Exception | None) -> None:
        self._transports.discard(self._tracked)
        super().connection_lost(exc)


async def _both(upward, downward) -> None:
    """Run both copies until the server's side ends (the client's ending first only ends the
    way up: the server may still answer); the first error cancels the other copy."""
    up, down = asyncio.ensure_future(upward), asyncio.ensure_future(downward)
    try:
        pending = {up, down}
        while down in pending:
            done, pending = await asyncio.wait(pending, return_when=asyncio.FIRST_COMPLETED)
            for task in done:
                task.result()
    finally:
        for task in (up, down):
            task.cancel()
        await asyncio.gather(up, down, return_exceptions=True)


async def _quietly(awaitable) -> None:
    try:
        await awaitable
    except (ConnectionError, OSError):
        pass


def _listening_socket(host: str, port: int) -> socket.socket:
    """One socket on the first address `host` resolves to (so that port 0 is one port)."""
    family, kind, proto, _, address = socket.getaddrinfo(
        host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)[0]
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(address)
        sock.listen(128)
        sock.setblocking(False)
    except OSError:
        sock.close()
        raise
    return sock


def _name(peer: Iterable | None) -> str:
    return 'client ' + (':'.join(str(p) for p in list(peer)[:2]) if peer else '?')
