"""The WebSocket front without ROS: its handshake rules as functions, and the front itself between
real sockets, in front of foxglove-sdk's server or of a stand-in server that records what it got
and sends what it is told to."""

import contextlib
import hashlib
import json
import pathlib
import socket
import struct
import threading
import time

import foxglove
import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

from tli_bringup.ws_front import (CLASSIC_SUBPROTOCOL, choose, classic_request, classic_response,
                                  parse_head, SDK_SUBPROTOCOL, STATUS_LINE, WsFront)

KEY = 'dGhlIHNhbXBsZSBub25jZQ=='           # RFC 6455's example key and its accept value
ACCEPT = 's3pPLMBiTxaQ9kYGzzhZRbK+xOo='


def request(*fields: str, start: str = 'GET / HTTP/1.1') -> bytes:
    return ('\r\n'.join([start, 'Host: 127.0.0.1', 'Upgrade: websocket', 'Connection: Upgrade',
                         f'Sec-WebSocket-Key: {KEY}', 'Sec-WebSocket-Version: 13', *fields])
            + '\r\n\r\n').encode()


# --- the rules ----------------------------------------------------------------------------------

@pytest.mark.parametrize('fields, kind', [
    (['Sec-WebSocket-Protocol: foxglove.sdk.v1'], 'sdk'),
    (['Sec-WebSocket-Protocol: foxglove.websocket.v1'], 'classic'),
    (['sec-websocket-protocol: foxglove.websocket.v1'], 'classic'),
    (['SEC-WEBSOCKET-PROTOCOL:foo ,  foxglove.websocket.v1 '], 'classic'),
    (['Sec-WebSocket-Protocol: foxglove.websocket.v1, foxglove.sdk.v1'], 'sdk'),
    (['Sec-WebSocket-Protocol: foo', 'sec-WebSocket-protocol: foxglove.sdk.v1'], 'sdk'),
    (['Sec-WebSocket-Protocol: foo,', ' \tfoxglove.websocket.v1'], 'classic'),   # folded
    (['Sec-WebSocket-Protocol: Foxglove.WebSocket.v1'], 'neither'),   # names are exact
    (['X-Sec-WebSocket-Protocol: foxglove.sdk.v1'], 'neither'),
    (['Sec-WebSocket-Protocol: foxglove.websocket.v2'], 'neither'),
    ([], 'neither'),
])
def test_the_subprotocol_offered_decides_what_the_front_does(fields, kind):
    assert choose(parse_head(request(*fields))) == kind


def test_a_classic_request_offers_the_new_name_once_and_keeps_every_other_field_in_order():
    head = parse_head(request('Origin: x', 'Sec-WebSocket-Protocol: foo,',
                              '  foxglove.websocket.v1', 'User-Agent: y',
                              'sec-websocket-protocol: bar'))
    renamed = classic_request(head)
    assert renamed.values('Sec-WebSocket-Protocol') == [SDK_SUBPROTOCOL]
    assert renamed.fields == tuple(
        (n, SDK_SUBPROTOCOL if n == 'Sec-WebSocket-Protocol' else v) for n, v in head.fields
        if n != 'sec-websocket-protocol')
    assert parse_head(renamed.encode()) == renamed


@pytest.mark.parametrize('answer, protocol', [
    (b'HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\n\r\n',
     CLASSIC_SUBPROTOCOL),
    (b'HTTP/1.1 400 Bad Request\r\nsec-websocket-protocol: foxglove.sdk.v1\r\n\r\n',
     SDK_SUBPROTOCOL),                               # only a 101 is renamed
], ids=['switch', 'refusal'])
def test_only_the_servers_switch_to_the_new_name_is_renamed(answer, protocol):
    head = classic_response(parse_head(answer, STATUS_LINE))
    assert head.values('Sec-WebSocket-Protocol') == [protocol]


@pytest.mark.parametrize('data', [
    b'\x00\xff\x16\x03\x01 garbage\r\n\r\n',                       # a TLS hello, say
    b'GET / HTTP/1.1\r\nno colon here\r\n\r\n',
    b'GET / HTTP/1.1\r\n continued first\r\n\r\n',
    b'GET / HTTP/1.1\r\nbad name: x\r\n\r\n',
    b'GET / HTTP/1.1\r\nHost: x\r\n',                              # no blank line
], ids=['tls hello', 'no colon', 'continuation first', 'space in name', 'no blank line'])
def test_what_is_not_an_http_request_head_is_refused(data):
    with pytest.raises(ValueError):
        parse_head(data)


# --- the front between sockets ----------------------------------------------------------------

@pytest.fixture
def fronts():
    started = []

    def start(upstream_port: int, **kwargs) -> WsFront:
        started.append(WsFront(upstream_port, **kwargs).start())
        return started[-1]

    yield start
    for front in started:
        front.stop()


@pytest.fixture
def sdk():
    """foxglove-sdk's server with one JSON channel."""
    context = foxglove.Context()
    channel = foxglove.Channel('/numbers', schema={'type': 'object'}, context=context)
    server = foxglove.start_server(name='front_test', port=0, context=context)
    yield server, channel
    server.stop()


class StandIn:
    """A server that records each connection's request head, answers `answer` and then sends
    `flood` bytes (counted in `sent`) as fast as the connection takes them."""

    def __init__(self, answer: bytes, flood: int = 0, sndbuf: int | None = None) -> None:
        self.answer, self.flood, self.sndbuf = answer, flood, sndbuf
        self.heads: list[bytes] = []
        self.received = bytearray()
        self.sent = 0
        self.closed = threading.Event()
        self._listener = socket.create_server(('127.0.0.1', 0))
        self.port = self._listener.getsockname()[1]
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        with contextlib.suppress(OSError):
            conn, _ = self._listener.accept()
            with conn:
                if self.sndbuf:
                    conn.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, self.sndbuf)
                data = b''
                while b'\r\n\r\n' not in data:
                    data += conn.recv(4096)
                head, _, rest = data.partition(b'\r\n\r\n')
                self.heads.append(head + b'\r\n\r\n')
                self.received += rest
                conn.sendall(self.answer)
                block = pattern(1 << 20)
                while self.sent < self.flood:
                    n = min(len(block), self.flood - self.sent)
                    conn.sendall(block[:n])
                    self.sent += n
                conn.settimeout(5.0)
                while chunk := conn.recv(65536):
                    self.received += chunk
        self.closed.set()

    def close(self) -> None:
        self._listener.close()


def pattern(size: int) -> bytes:
    return bytes(range(256)) * (size // 256)


SWITCH = (b'HTTP/1.1 101 Switching Protocols\r\nconnection: Upgrade\r\nupgrade: websocket\r\n'
          b'sec-websocket-accept: ' + ACCEPT.encode() + b'\r\n'
          b'sec-websocket-protocol: foxglove.sdk.v1\r\n\r\n')


def raw_client(port: int, data: bytes = b'', rcvbuf: int | None = None) -> socket.socket:
    sock = socket.socket()
    if rcvbuf:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    sock.settimeout(5.0)
    sock.connect(('127.0.0.1', port))
    sock.sendall(data)
    return sock


def read_until(sock: socket.socket, size: int) -> bytes:
    data = bytearray()
    while len(data) < size:
        chunk = sock.recv(size - len(data))
        if not chunk:
            break
        data += chunk
    return bytes(data)


def read_to_end(sock: socket.socket) -> bytes:
    data = bytearray()
    with contextlib.suppress(ConnectionResetError):
        while chunk := sock.recv(65536):
            data += chunk
    return bytes(data)


def test_a_client_offering_only_the_first_name_is_served_under_it_by_the_sdk(fronts, sdk):
    server, channel = sdk
    front = fronts(server.port)
    with connect(f'ws://127.0.0.1:{front.port}', subprotocols=[CLASSIC_SUBPROTOCOL],
                 open_timeout=5, ping_interval=None) as ws:
        assert ws.subprotocol == CLASSIC_SUBPROTOCOL
        ops = [json.loads(ws.recv(timeout=5)) for _ in range(2)]
        assert [op['op'] for op in ops] == ['serverInfo', 'advertise']
        assert ops[0]['name'] == 'front_test'
        channel_id = ops[1]['channels'][0]['id']
        ws.send(json.dumps({'op': 'subscribe',
                            'subscriptions': [{'id': 3, 'channelId': channel_id}]}))
        deadline = time.monotonic() + 5.0
        while not channel.has_sinks() and time.monotonic() < deadline:
            time.sleep(0.01)
        channel.log({'n': 7})
        data = ws.recv(timeout=5)
        assert data[0] == 1 and int.from_bytes(data[1:5], 'little') == 3
        assert json.loads(data[13:]) == {'n': 7}
    assert front.counts['classic'] == 1


def test_the_renamed_handshake_reaches_the_server_and_the_client_with_what_follows(fronts):
    stand_in = StandIn(SWITCH + b'first frame bytes')
    front = fronts(stand_in.port)
    sent = request('origin: http://x', 'SEC-WEBSOCKET-PROTOCOL: foo,', ' foxglove.websocket.v1')
    client = raw_client(front.port, sent + b'early client bytes')
    renamed = SWITCH.replace(b'foxglove.sdk.v1', b'foxglove.websocket.v1')
    assert read_until(client, len(renamed) + 17) == renamed + b'first frame bytes'
    client.sendall(b' and later ones')
    client.close()
    assert stand_in.closed.wait(5.0)
    got = parse_head(stand_in.heads[0])
    assert got == classic_request(parse_head(sent))
    assert got.values('sec-websocket-protocol') == [SDK_SUBPROTOCOL]
    assert bytes(stand_in.received) == b'early client bytes and later ones'
    stand_in.close()


def test_a_client_offering_the_new_name_passes_byte_for_byte(fronts):
    stand_in = StandIn(SWITCH + b'data')
    front = fronts(stand_in.port)
    sent = request('sEc-WeBsOcKeT-pRoToCoL:  foxglove.sdk.v1 ,foo')
    client = raw_client(front.port, sent)
    assert read_until(client, len(SWITCH) + 4) == SWITCH + b'data'
    client.close()
    assert stand_in.closed.wait(5.0)
    assert stand_in.heads == [sent]
    assert front.counts['sdk'] == 1 and front.counts['classic'] == 0
    stand_in.close()


def test_a_client_offering_neither_name_gets_the_sdks_refusal(fronts, sdk):
    server, _ = sdk
    front = fronts(server.port)
    with pytest.raises(InvalidStatus) as refused:
        connect(f'ws://127.0.0.1:{front.port}', subprotocols=['foo'], open_timeout=5)
    assert refused.value.response.status_code == 400
    assert b'Missing expected sec-websocket-protocol header' in refused.value.response.body
    assert front.counts['neither'] == 1


def test_a_silent_client_is_answered_408_and_closed_and_the_front_goes_on(fronts, sdk):
    server, _ = sdk
    front = fronts(server.port, head_timeout=0.3)
    started = time.monotonic()
    silent = raw_client(front.port)
    answer = read_to_end(silent)
    assert answer.startswith(b'HTTP/1.1 408 Request Timeout\r\n')
    assert 0.25 < time.monotonic() - started < 3.0
    assert front.counts['refused 408'] == 1
    with connect(f'ws://127.0.0.1:{front.port}', subprotocols=[SDK_SUBPROTOCOL],
                 open_timeout=5) as ws:
        assert json.loads(ws.recv(timeout=5))['op'] == 'serverInfo'


@pytest.mark.parametrize('data, status', [
    (b'\x16\x03\x01\x02\x00\x01\x00\x01\xfc\x03\x03' + bytes(40) + b'\r\n\r\n', 400),
    (b'GET / HTTP/1.1\r\nX-Long: ' + b'a' * 20000, 431),          # never ends
    (request('X-Long: ' + 'a' * 20000), 431),
], ids=['tls hello', 'endless head', 'long head'])
def test_garbage_and_overlong_heads_are_refused_and_the_front_goes_on(fronts, sdk, data, status):
    server, _ = sdk
    front = fronts(server.port, max_head=16384)
    client = raw_client(front.port, data)
    assert read_to_end(client).startswith(f'HTTP/1.1 {status} '.encode())
    assert front.counts[f'refused {status}'] == 1
    with connect(f'ws://127.0.0.1:{front.port}', subprotocols=[CLASSIC_SUBPROTOCOL],
                 open_timeout=5) as ws:
        assert json.loads(ws.recv(timeout=5))['op'] == 'serverInfo'


def _kernel_buffers() -> int:
    """The most the kernel may hold on the front's two sockets of one connection (autotuned
    receive and send buffers), and on the stand-in's and the client's (set small below)."""
    def most(name: str) -> int:
        return int(pathlib.Path(f'/proc/sys/net/ipv4/{name}').read_text().split()[2])
    return most('tcp_rmem') + most('tcp_wmem') + 4 * 65536


def test_a_client_that_never_reads_does_not_grow_the_front(fronts):
    chunk = 65536
    limit = _kernel_buffers() + 8 * chunk + (1 << 20)
    total = limit + (32 << 20)       # more than all buffers on the way can hold
    stand_in = StandIn(SWITCH, flood=total, sndbuf=65536)
    front = fronts(stand_in.port, chunk=chunk)
    client = raw_client(front.port, request(f'Sec-WebSocket-Protocol: {SDK_SUBPROTOCOL}'),
                        rcvbuf=65536)
    last, still_since = -1, time.monotonic()
    deadline = time.monotonic() + 20.0
    while time.monotonic() - still_since < 0.5 and time.monotonic() < deadline:
        time.sleep(0.05)
        if stand_in.sent != last:
            last, still_since = stand_in.sent, time.monotonic()
    assert stand_in.sent < limit, f'the front took {stand_in.sent} bytes for a stuck client'
    assert front.buffered() <= 2 * chunk
    # and nothing was lost: all of it arrives once the client reads
    client.settimeout(10.0)
    got = read_until(client, len(SWITCH) + total)
    assert got[:len(SWITCH)] == SWITCH and len(got) == len(SWITCH) + total
    block = pattern(1 << 20)
    expected = hashlib.sha256()
    for start in range(0, total, len(block)):
        expected.update(block[:min(len(block), total - start)])
    assert hashlib.sha256(got[len(SWITCH):]).digest() == expected.digest()
    client.close()
    stand_in.close()


def test_a_client_that_vanishes_mid_stream_is_forgotten_by_the_front_and_the_sdk(fronts, sdk):
    server, channel = sdk
    front = fronts(server.port)
    with connect(f'ws://127.0.0.1:{front.port}', subprotocols=[CLASSIC_SUBPROTOCOL],
                 open_timeout=5, ping_interval=None) as ws:
        ops = [json.loads(ws.recv(timeout=5)) for _ in range(2)]
        ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': 1, 'channelId': ops[1]['channels'][0]['id']}]}))
        deadline = time.monotonic() + 5.0
        while not channel.has_sinks() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert channel.has_sinks()
        ws.socket.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack('ii', 1, 0))
        ws.socket.close()            # a reset, not a goodbye
    deadline = time.monotonic() + 5.0
    while (channel.has_sinks() or not front.counts['vanished']) and time.monotonic() < deadline:
        channel.log({'n': 1})
        time.sleep(0.02)
    assert not channel.has_sinks(), 'the sdk still serves the vanished client'
    assert front.counts['vanished'] == 1 and front.buffered() == 0
    with connect(f'ws://127.0.0.1:{front.port}', subprotocols=[SDK_SUBPROTOCOL],
                 open_timeout=5) as fresh:
        assert json.loads(fresh.recv(timeout=5))['op'] == 'serverInfo'


def test_stop_closes_every_connection_and_the_port_and_leaves_no_thread(sdk):
    server, _ = sdk
    front = WsFront(server.port).start()
    port = front.port
    with connect(f'ws://127.0.0.1:{port}', subprotocols=[CLASSIC_SUBPROTOCOL], open_timeout=5,
                 ping_interval=None) as ws:
        assert json.loads(ws.recv(timeout=5))['op'] == 'serverInfo'
        silent = raw_client(port)
        front.stop()
        assert read_to_end(silent) == b''
        with pytest.raises(ConnectionClosed):    # the connection is gone
            while True:
                ws.recv(timeout=5)
    assert not any(t.name == 'ws_front' for t in threading.enumerate())
    with pytest.raises(ConnectionRefusedError):
        raw_client(port)
    again = WsFront(server.port, port=port).start()     # the port is free again
    again.stop()
    front.stop()                                        # a second stop does nothing


def test_a_taken_port_is_an_os_error_and_leaves_no_thread(fronts, sdk):
    server, _ = sdk
    front = fronts(server.port)
    before = threading.active_count()
    with pytest.raises(OSError):
        WsFront(server.port, port=front.port).start()
    assert threading.active_count() == before


def test_a_server_that_cannot_be_reached_is_a_502_for_the_client(fronts):
    with socket.create_server(('127.0.0.1', 0)) as gone:
        port = gone.getsockname()[1]
    front = fronts(port)
    client = raw_client(front.port, request(f'Sec-WebSocket-Protocol: {CLASSIC_SUBPROTOCOL}'))
    assert read_to_end(client).startswith(b'HTTP/1.1 502 Bad Gateway\r\n')
    assert front.counts['refused 502'] == 1
