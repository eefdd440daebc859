"""Child processes of the package's tools, benchmarks and tests (nodes, the recorder, echo).

One way to start them and one way to stop them, as ``CONVENTIONS`` asks of multi-process work:

- :func:`start` runs a command (never through a shell) in its own session
  (``start_new_session=True``: a Ctrl-C in the parent's terminal reaches the parent only, which
  stops its children itself), stdin from ``/dev/null``, stdout and stderr into one log, and
  SIGINT/SIGTERM at their default disposition whatever the parent inherited (a shell script
  cannot trap a signal that was ignored when it started — e.g. a parent run as a background
  job of a script — and then never forwards the stop to its nodes).
- :func:`stop` / :func:`stop_all` send SIGINT (what Ctrl-C sends; a node's ``spin`` returns and
  the process exits 0), wait, and SIGKILL what has not exited after ``timeout`` seconds
  (:func:`wait_or_kill`, also for a process signalled some other way) together with every
  process it started (a script's nodes live in process groups of their own). The caller
  asserts or reports the status.
- :func:`node_env` is the environment of a node process on a loopback DDS domain.

Example::

    from zeppelin_swarm import processes

    proc = processes.start(processes.module_command('zeppelin_swarm.nodes.plant', '--ros-args'),
                           processes.node_env(42), log=open('plant.log', 'wb'))
    ...
    assert processes.stop(proc) == 0
"""
import os
import signal
import subprocess
import sys

from .ros.discovery import localhost_env

__all__ = ['descendants', 'module_command', 'node_env', 'start', 'stop', 'stop_all',
           'wait_or_kill']


def module_command(module, *args):
    """``[sys.executable, '-m', module, *args]``: run ``module`` with this interpreter."""
    return [sys.executable, '-m', module, *map(str, args)]


def node_env(domain_id, base=None, backend='dds'):
    """Environment of a process on ``domain_id`` with loopback discovery and ``backend``.

    A copy of ``base`` (default ``os.environ``) through
    :func:`~zeppelin_swarm.ros.discovery.localhost_env` (``ROS_DOMAIN_ID``,
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, ``PYTHONUNBUFFERED=1``, ``CYCLONEDDS_URI`` the
    links' timing :data:`~zeppelin_swarm.ros.discovery.LINKS` with ``ZEPPELIN_LINKS=1``), with
    ``ZEPPELIN_BACKEND=backend`` (``dds`` or ``rclpy``) and no ``ROS_STATIC_PEERS``. With
    ``backend='rclpy'`` a ``CYCLONEDDS_URI`` of ``base`` is kept after it (and then rules
    discovery for every process, the DDS-backend ones too): rmw_cyclonedds_cpp is configured
    through it.
    """
    if backend not in ('dds', 'rclpy'):
        raise ValueError(f'backend: expected dds or rclpy, got {backend!r}')
    base = dict(os.environ if base is None else base)
    uri = base.get('CYCLONEDDS_URI', '').strip() if backend == 'rclpy' else ''
    env = localhost_env(domain_id, base)
    env['ZEPPELIN_BACKEND'] = backend
    env.pop('ROS_STATIC_PEERS', None)
    if uri:
        env['CYCLONEDDS_URI'] = ','.join(u for u in (env.get('CYCLONEDDS_URI'), uri) if u)
        env.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)
    return env


def start(cmd, env, log=None, cwd=None, **popen):
    """Start ``cmd`` (a list) in a new session; returns the :class:`subprocess.Popen`.

    Parameters
    ----------
    cmd : list of str
        The program and its arguments (no shell).
    env : dict
        Its environment (e.g. :func:`node_env`).
    log : file object, optional
        Opened for writing (binary); gets stdout and stderr. Default: both discarded.
    cwd : str or Path, optional
        Working directory.
    **popen
        Further :class:`subprocess.Popen` arguments (they override the defaults above).
    """
    kwargs = dict(env=env, cwd=cwd, stdin=subprocess.DEVNULL,
                  stdout=subprocess.DEVNULL if log is None else log,
                  stderr=subprocess.STDOUT if log is not None else subprocess.DEVNULL,
                  start_new_session=True)
    if _stop_signals_ignored():       # inherited by exec: undo it in the child only
        kwargs['preexec_fn'] = _default_stop_signals
    kwargs.update(popen)
    return subprocess.Popen(list(map(str, cmd)), **kwargs)


def _stop_signals_ignored():
    try:
        return signal.SIG_IGN in (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM))
    except ValueError:          # not the main thread of the main interpreter
        return False


def _default_stop_signals():
    """In the child before exec: SIGINT and SIGTERM back to their default disposition."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def descendants(pid):
    """Pids of every living process below ``pid`` (children first found by ``/proc``)."""
    children = {}
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            try:
                with open(f'/proc/{entry}/stat') as f:
                    ppid = int(f.read().rsplit(')', 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry))
    out, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), ()):
            out.append(child)
            todo.append(child)
    return out


def wait_or_kill(proc, timeout=10.0):
    """Wait up to ``timeout`` seconds for ``proc`` to exit (it has been told to stop), then
    SIGKILL it and every process below it (a script's nodes would outlive it otherwise).
    Returns the return code, or ``'killed (no exit within T s)'``."""
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        for pid in [proc.pid, *descendants(proc.pid)]:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        proc.wait()
        return f'killed (no exit within {timeout:g} s)'


def stop_all(procs, timeout=10.0):
    """SIGINT every running process of ``procs`` first, then :func:`wait_or_kill` each in turn
    (so they shut down in parallel). Returns the exit statuses in the order of ``procs``."""
    procs = list(procs)
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    return [wait_or_kill(proc, timeout) for proc in procs]


def stop(proc, timeout=10.0):
    """SIGINT ``proc`` (when running), wait, SIGKILL after ``timeout``; returns its exit status
    (see :func:`wait_or_kill`)."""
    return stop_all([proc], timeout)[0]
