"""Headless Chromium driven through its DevTools protocol (the live view's page tests).

Debian's ``chromium`` package; where it is absent the tests that need it skip with
:data:`MISSING` as the reason (CI then still tests the view with the Python WebSocket client).
Chromium is started with ``--remote-debugging-port=0`` in its own session and a throw-away
profile; its DevTools WebSocket is spoken with ``websockets``' synchronous client.
"""
import base64
import json
import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
import urllib.request

from zeppelin_swarm.tools.ws_client import open_websocket

__all__ = ['Chromium', 'CHROMIUM', 'MISSING']

CHROMIUM = shutil.which('chromium') or shutil.which('chromium-browser')
MISSING = ('no chromium on PATH (Debian package "chromium"); the page is tested through the '
           'Python Foxglove client instead (test_view_streams_the_published_states)')


class Chromium:
    """One headless Chromium showing ``url``; :meth:`evaluate` runs JavaScript in the page."""

    def __init__(self, url, width=1280, height=900, timeout=60.0):
        self.profile = tempfile.mkdtemp(prefix='zs-chromium-')
        self.proc = subprocess.Popen(
            [CHROMIUM, '--headless', '--no-sandbox', '--disable-gpu', '--no-first-run',
             '--disable-quic', '--disable-background-networking', '--disable-component-update',
             '--disable-sync', '--disable-extensions', '--remote-debugging-address=127.0.0.1',
             '--remote-debugging-port=0', f'--user-data-dir={self.profile}',
             f'--window-size={width},{height}', url],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
        end = time.monotonic() + timeout
        port = None
        while port is None:
            line = self.proc.stderr.readline().decode(errors='replace')
            m = re.search(r'DevTools listening on ws://127\.0\.0\.1:(\d+)/', line)
            if m:
                port = int(m.group(1))
            elif not line and self.proc.poll() is not None:
                raise RuntimeError(f'chromium exited ({self.proc.returncode}) before DevTools')
            if time.monotonic() > end:
                raise RuntimeError('chromium: no DevTools endpoint')
        pages = []
        while not pages:
            with urllib.request.urlopen(f'http://127.0.0.1:{port}/json/list', timeout=10) as r:
                pages = [p for p in json.load(r) if p.get('type') == 'page']
            if time.monotonic() > end:
                raise RuntimeError('chromium: no page target')
        self.ws = open_websocket(pages[0]['webSocketDebuggerUrl'], timeout=timeout)
        self._id = 0

    def command(self, method, timeout=30.0, **params):
        """One DevTools command; its ``result``."""
        self._id += 1
        self.ws.send(json.dumps(dict(id=self._id, method=method, params=params)))
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                msg = json.loads(self.ws.recv(timeout=max(0.0, end - time.monotonic())))
            except TimeoutError:
                break
            if msg.get('id') == self._id:
                if 'error' in msg:
                    raise RuntimeError(f'{method}: {msg["error"]}')
                return msg['result']
        raise TimeoutError(f'{method}: no answer within {timeout:g} s')

    def evaluate(self, expression):
        """The JSON value of ``expression`` in the page (awaited when it is a promise)."""
        out = self.command('Runtime.evaluate', expression=expression, returnByValue=True,
                           awaitPromise=True)
        if 'exceptionDetails' in out:
            raise RuntimeError(f'{expression}: {out["exceptionDetails"]}')
        return out['result'].get('value')

    def screenshot(self, path):
        data = self.command('Page.captureScreenshot', format='png')['data']
        with open(path, 'wb') as fh:
            fh.write(base64.b64decode(data))

    def close(self):
        self.ws.close()
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)
        self.proc.stderr.close()
        shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
