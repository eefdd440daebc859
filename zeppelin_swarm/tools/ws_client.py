"""A Foxglove WebSocket protocol client (tests, ``bench view``) on the ``websockets`` package.

The live view serves its scene with ``foxglove-sdk`` (``docs/view.md``); this client speaks
the same protocol a Foxglove app or the view's page speaks (subprotocol ``foxglove.sdk.v1``):
it reads the server's ``advertise`` / ``advertiseServices`` JSON, subscribes to channels by
topic, decodes binary ``messageData`` frames (opcode 1: uint32 subscription id, uint64 log
time [ns], payload) and calls services (opcode 2 out, 3 back: uint32 service id, uint32 call
id, uint32 encoding length, encoding, payload). The WebSocket itself (RFC 6455 framing,
pings, close) is ``websockets.sync.client``.
"""
import json
import struct
import time

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

__all__ = ['FoxgloveClient', 'SUBPROTOCOL', 'open_websocket']

SUBPROTOCOL = 'foxglove.sdk.v1'


def open_websocket(url, subprotocol=None, timeout=10.0):
    """A synchronous client connection to ``url`` (no size limit, no compression): a refused
    or failed connection raises OSError, as the tests' retry loops expect."""
    try:
        # entered as its context manager (websockets >= 17.1 deprecates using connect()'s
        # return directly; entering yields the open ClientConnection in every version);
        # the caller closes it
        return connect(url, subprotocols=[subprotocol] if subprotocol else None,
                       open_timeout=timeout, max_size=None, compression=None).__enter__()
    except OSError:
        raise
    except Exception as exc:            # noqa: BLE001 - websockets' handshake errors
        raise ConnectionError(f'{url}: no WebSocket connection ({exc})') from exc


class FoxgloveClient:
    """A connection to a Foxglove WebSocket server at ``ws://host:port``.

    ``channels`` (topic -> advertised channel dict) and ``services`` (name -> dict) fill as the
    server advertises them, while :meth:`poll` reads.
    """

    def __init__(self, host='127.0.0.1', port=8765, timeout=10.0):
        self.ws = open_websocket(f'ws://{host}:{port}/', SUBPROTOCOL, timeout)
        self.channels, self.services = {}, {}
        self.server_info = None
        self._subs = {}           # subscription id -> topic
        self._calls = {}          # call id -> (ok, payload or message)
        self._next = 1

    def poll(self, timeout=1.0):
        """Read messages for up to ``timeout`` s; returns the data messages read as
        ``[(topic, log_time_ns, payload bytes)]``."""
        out = []
        end = time.monotonic() + timeout
        while True:
            try:
                msg = self.ws.recv(timeout=max(0.0, end - time.monotonic()))
            except TimeoutError:
                return out
            except ConnectionClosed as exc:
                raise ConnectionError(f'the view closed the connection ({exc})') from exc
            if isinstance(msg, str):
                self._on_text(json.loads(msg))
            elif msg[:1] == b'\x01':
                sub, t_ns = struct.unpack_from('<IQ', msg, 1)
                out.append((self._subs.get(sub), t_ns, msg[13:]))
            elif msg[:1] == b'\x03':
                _, call, n = struct.unpack_from('<III', msg, 1)
                self._calls[call] = (True, msg[13 + n:])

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
        self.ws.send(json.dumps(dict(op='subscribe', subscriptions=subs)))

    def call(self, name, request, timeout=15.0):
        """Call service ``name`` with a JSON ``request``; ``(ok, answer)``: the decoded JSON
        answer, or the server's failure message."""
        if not self.wait_for(lambda: name in self.services, timeout):
            raise TimeoutError(f'service {name} not advertised (have {sorted(self.services)})')
        call, self._next = self._next, self._next + 1
        enc = b'json'
        payload = json.dumps(request).encode()
        self.ws.send(b'\x02' + struct.pack('<III', self.services[name]['id'], call, len(enc))
                     + enc + payload)
        if not self.wait_for(lambda: call in self._calls, timeout):
            raise TimeoutError(f'no answer from {name} within {timeout:g} s')
        ok, data = self._calls.pop(call)
        return ok, (json.loads(data) if ok else data)

    def close(self):
        self.ws.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
