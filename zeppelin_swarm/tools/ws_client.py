"""A small Foxglove WebSocket protocol client on the standard library (tests, ``bench view``).

The live view serves its scene with ``foxglove-sdk`` (``docs/view.md``); this client speaks
the same protocol a Foxglove app or the view's page speaks (subprotocol ``foxglove.sdk.v1``):
it reads the server's ``advertise`` / ``advertiseServices`` JSON, subscribes to channels by
topic, decodes binary ``messageData`` frames (opcode 1: uint32 subscription id, uint64 log
time [ns], payload) and calls services (opcode 2 out, 3 back: uint32 service id, uint32 call
id, uint32 encoding length, encoding, payload). RFC 6455 framing: client frames masked,
server frames not; no extensions. Loopback use only.
"""
import base64
import json
import os
import select
import socket
import struct
import time

__all__ = ['WebSocket', 'FoxgloveClient', 'SUBPROTOCOL']

SUBPROTOCOL = 'foxglove.sdk.v1'


class WebSocket:
    """A client WebSocket connection to ``ws://host:port/path`` (RFC 6455, no extensions)."""

    def __init__(self, host='127.0.0.1', port=8765, path='/', subprotocol=None, timeout=10.0):
        self.sock = socket.create_connection((host, port), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        proto = f'Sec-WebSocket-Protocol: {subprotocol}\r\n' if subprotocol else ''
        self.sock.sendall((f'GET {path} HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket'
                           f'\r\nConnection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n'
                           f'Sec-WebSocket-Version: 13\r\n{proto}\r\n').encode())
        head = b''
        while b'\r\n\r\n' not in head:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise ConnectionError('the server closed the connection during the handshake')
            head += chunk
        head, self._buf = head.split(b'\r\n\r\n', 1)
        if b' 101 ' not in head.split(b'\r\n', 1)[0]:
            raise ConnectionError(f'no WebSocket upgrade: {head.splitlines()[0]!r}')

    # -- framing -----------------------------------------------------------------------------
    def _read(self, n):
        while len(self._buf) < n:
            chunk = self.sock.recv(65536)
            if not chunk:
                raise ConnectionError('the server closed the connection')
            self._buf += chunk
        out, self._buf = self._buf[:n], self._buf[n:]
        return out

    def _frame(self):
        b0, b1 = self._read(2)
        n = b1 & 0x7F
        if n == 126:
            n = struct.unpack('>H', self._read(2))[0]
        elif n == 127:
            n = struct.unpack('>Q', self._read(8))[0]
        return b0 & 0x0F, self._read(n)

    def _send(self, opcode, data):
        mask = os.urandom(4)
        n = len(data)
        head = bytes([0x80 | opcode])
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 65536:
            head += bytes([0x80 | 126]) + struct.pack('>H', n)
        else:
            head += bytes([0x80 | 127]) + struct.pack('>Q', n)
        body = bytes(b ^ mask[k % 4] for k, b in enumerate(data))
        self.sock.sendall(head + mask + body)

    def send_json(self, obj):
        self._send(0x1, json.dumps(obj).encode())

    def recv(self, timeout):
        """The next ``(opcode, payload)`` within ``timeout`` s, or None; answers pings."""
        end = time.monotonic() + timeout
        while True:
            if not self._buf:
                ready, _, _ = select.select([self.sock], [], [], max(0.0, end - time.monotonic()))
                if not ready:
                    return None
            self.sock.settimeout(5.0)       # a frame that has begun arrives whole
            opcode, data = self._frame()
            if opcode == 0x8:
                raise ConnectionError('the server closed the connection')
            if opcode == 0x9:
                self._send(0xA, data)
                continue
            return opcode, data

    def close(self):
        try:
            self._send(0x8, b'\x03\xe8')
        except OSError:
            pass
        self.sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class FoxgloveClient(WebSocket):
    """A connection to a Foxglove WebSocket server at ``ws://host:port``.

    ``channels`` (topic -> advertised channel dict) and ``services`` (name -> dict) fill as the
    server advertises them, while :meth:`poll` reads.
    """

    def __init__(self, host='127.0.0.1', port=8765, timeout=10.0):
        super().__init__(host, port, '/', SUBPROTOCOL, timeout)
        self.channels, self.services = {}, {}
        self.server_info = None
        self._subs = {}           # subscription id -> topic
        self._calls = {}          # call id -> (ok, payload or message)
        self._next = 1

    # -- protocol ----------------------------------------------------------------------------
    def poll(self, timeout=1.0):
        """Read frames for up to ``timeout`` s; returns the data messages read as
        ``[(topic, log_time_ns, payload bytes)]``."""
        out = []
        end = time.monotonic() + timeout
        while True:
            frame = self.recv(max(0.0, end - time.monotonic()))
            if frame is None:
                return out
            opcode, data = frame
            if opcode == 0x1:
                self._on_text(json.loads(data))
            elif opcode == 0x2 and data[:1] == b'\x01':
                sub, t_ns = struct.unpack_from('<IQ', data, 1)
                out.append((self._subs.get(sub), t_ns, data[13:]))
            elif opcode == 0x2 and data[:1] == b'\x03':
                _, call, n = struct.unpack_from('<III', data, 1)
                self._calls[call] = (True, data[13 + n:])

    def _on_text(self, msg):
        op = msg.get('op')
        if op == 'serverInfo':
            self.server_info = msg
        elif op == 'advertise':
            for ch in msg['channels']:
                self.channels[ch['topic']] = ch
        elif op == 'unadvertise':
            gone = set(msg['channelIds'])
            self.channels = {t: c for t, c in self.channels.items() if c['id'] not in gone}
        elif op == 'advertiseServices':
            for s in msg['services']:
                self.services[s['name']] = s
        elif op == 'serviceCallFailure':
            self._calls[msg['callId']] = (False, msg.get('message', ''))

    def wait_for(self, cond, timeout=10.0):
        """Poll until ``cond()`` is true; False after ``timeout`` s."""
        end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > end:
                return False
            self.poll(0.1)
        return True

    def subscribe(self, *topics, timeout=10.0):
        """Subscribe to the channels of ``topics`` (waits for their advertisement)."""
        if not self.wait_for(lambda: all(t in self.channels for t in topics), timeout):
            missing = sorted(set(topics) - set(self.channels))
            raise TimeoutError(f'channels {missing} not advertised within {timeout:g} s '
                               f'(advertised: {sorted(self.channels)})')
        subs = []
        for t in topics:
            sid, self._next = self._next, self._next + 1
            self._subs[sid] = t
            subs.append(dict(id=sid, channelId=self.channels[t]['id']))
        self.send_json(dict(op='subscribe', subscriptions=subs))

    def call(self, name, request, timeout=15.0):
        """Call service ``name`` with a JSON ``request``; ``(ok, answer)``: the decoded JSON
        answer, or the server's failure message."""
        if not self.wait_for(lambda: name in self.services, timeout):
            raise TimeoutError(f'service {name} not advertised (have {sorted(self.services)})')
        call, self._next = self._next, self._next + 1
        enc = b'json'
        payload = json.dumps(request).encode()
        self._send(0x2, b'\x02' + struct.pack('<III', self.services[name]['id'], call, len(enc))
                   + enc + payload)
        if not self.wait_for(lambda: call in self._calls, timeout):
            raise TimeoutError(f'no answer from {name} within {timeout:g} s')
        ok, data = self._calls.pop(call)
        return ok, (json.loads(data) if ok else data)
