"""Test hosts: network namespaces on one Ethernet segment, made by ``scripts/hosts.sh``.

:class:`Hosts` is the fixture's object: ``up(n)`` makes hosts 1..n (each with its own address
on a bridge that lives in a switch namespace of its own), ``command(i, cmd)`` prefixes a
command so it runs on host i, ``cut`` / ``heal`` / ``loss`` change host i's link, and ``down``
removes everything. ``entered(i)`` puts the calling thread on host i for a while, so the
test's own DDS probe can listen from a host. Every address is inside namespaces made here.
:func:`hosts_missing` says why hosts cannot be made on this machine (not root, no ``ip netns``),
for a skip with a reason.
"""
import contextlib
import ctypes
import os
import shutil
import subprocess

from procs import ROOT

__all__ = ['Hosts', 'hosts_missing', 'iptables_missing']

SCRIPT = ROOT / 'scripts' / 'hosts.sh'


def hosts_missing():
    """None when network namespaces can be made here, else the reason."""
    if os.geteuid() != 0:
        return 'test hosts need root (network namespaces; scripts/hosts.sh)'
    if shutil.which('ip') is None:
        return 'test hosts need iproute2 (ip netns)'
    probe = f'zprobe-{os.getpid()}'
    res = subprocess.run(['ip', 'netns', 'add', probe], capture_output=True, text=True)
    if res.returncode != 0:
        return f'ip netns add failed here: {res.stderr.strip()}'
    subprocess.run(['ip', 'netns', 'delete', probe], capture_output=True)
    return None


def iptables_missing():
    """None when iptables can drop packets inside a namespace, else the reason."""
    if shutil.which('iptables') is None:
        return 'packet loss needs iptables (apt install iptables): not installed here'
    return None


class Hosts:
    """Hosts ``<prefix>-1 .. <prefix>-n`` with addresses ``10.231.0.i`` (``net``)."""

    def __init__(self, prefix, net='10.231.0'):
        self.prefix, self.net, self.n = prefix, net, 0

    def _run(self, *args):
        env = dict(os.environ, ZEPPELIN_HOSTS_NET=self.net)
        res = subprocess.run([str(SCRIPT), *map(str, args)], capture_output=True, text=True,
                             env=env, timeout=60)
        assert res.returncode == 0, (args, res.stdout, res.stderr)
        return res.stdout

    def up(self, n):
        self.down()                      # a crashed run's leftovers
        out = self._run('up', n, self.prefix)
        self.n = n
        return [line.split() for line in out.splitlines()]

    def address(self, i):
        return f'{self.net}.{i}'

    def command(self, i, cmd):
        """``cmd`` (a list) run on host ``i``."""
        return ['ip', 'netns', 'exec', f'{self.prefix}-{i}', *map(str, cmd)]

    @contextlib.contextmanager
    def entered(self, i):
        """Run the ``with`` block's code on host ``i``: the calling thread joins that host's
        network namespace (setns(2) with CLONE_NEWNET; a Linux namespace is per thread) and goes
        back to its own on leaving. Sockets and threads made inside, e.g. a DDS participant's,
        stay on host ``i`` after the block."""
        clone_newnet = 0x40000000
        libc = ctypes.CDLL(None, use_errno=True)
        own = os.open('/proc/thread-self/ns/net', os.O_RDONLY)
        host = os.open(f'/var/run/netns/{self.prefix}-{i}', os.O_RDONLY)
        try:
            if libc.setns(host, clone_newnet) != 0:
                raise OSError(ctypes.get_errno(), f'setns to {self.prefix}-{i}')
            try:
                yield
            finally:
                if libc.setns(own, clone_newnet) != 0:
                    raise OSError(ctypes.get_errno(), 'setns back to the test\'s own network')
        finally:
            os.close(own)
            os.close(host)

    def cut(self, i):
        self._run('cut', i, self.prefix)

    def heal(self, i):
        self._run('heal', i, self.prefix)

    def loss(self, i, fraction):
        self._run('loss', i, fraction, self.prefix)

    def down(self):
        self._run('down', self.prefix)
        self.n = 0
