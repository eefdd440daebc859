"""Multi-process test harness: each node a real OS process on a private DDS domain.

Nodes start as ``python -m zeppelin_swarm.nodes.<node> --ros-args ...`` in their own session
(``start_new_session=True``) with ``ROS_DOMAIN_ID`` unique to the test,
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (unicast discovery on loopback) and
``PYTHONUNBUFFERED=1``. Readiness is awaited by polling a condition (first message seen, a log
line printed), never by sleeping a fixed time; teardown is SIGINT, wait, then SIGKILL
(:mod:`zeppelin_swarm.processes`), and the caller asserts the exit status.
"""
import os
import signal
import time
from pathlib import Path

import pytest

from zeppelin_swarm import processes
from zeppelin_swarm.processes import node_env
from zeppelin_swarm.ros import node_api

__all__ = ['ROOT', 'node_env', 'NodeProcess', 'Swarm', 'Probe', 'wait_until', 'jazzy_missing',
           'fly_with_fault', 'fly_swarm', 'scenario1_flight', 'start_swarm_across']

ROOT = Path(__file__).resolve().parents[1]


class NodeProcess:
    """One node as an OS process; stdout and stderr go to ``log_dir/label.log``.

    Parameters
    ----------
    node : str
        Module name under ``zeppelin_swarm.nodes`` (``leader``, ``follower``, ``plant``).
    ros_args : list of str
        Arguments after ``--ros-args``.
    domain_id : int
        ROS_DOMAIN_ID of the test.
    log_dir : pathlib.Path
        Where the log file goes.
    label : str
        Name of the process in messages and of its log file.
    netns : str, optional
        Run it on that test host (``ip netns exec``, :mod:`hosts`), discovering its peers by
        multicast on the hosts' segment; default: this host, discovery on loopback.
    """

    def __init__(self, node, ros_args, domain_id, log_dir, label, netns=None):
        self.label = label
        self.log_path = Path(log_dir) / f'{label}.log'
        self._log = open(self.log_path, 'wb')
        cmd = processes.module_command(f'zeppelin_swarm.nodes.{node}', '--ros-args', *ros_args)
        env = node_env(domain_id)
        if netns is not None:
            cmd = ['ip', 'netns', 'exec', netns, *cmd]
            env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
        self.popen = processes.start(cmd, env, self._log, cwd=ROOT)

    def output(self):
        """Everything the process has printed so far."""
        self._log.flush()
        return self.log_path.read_text(errors='replace')

    def alive(self):
        return self.popen.poll() is None

    def interrupt(self):
        """Send SIGINT (what Ctrl-C sends) if still running; :meth:`stop` collects the status."""
        if self.alive():
            self.popen.send_signal(signal.SIGINT)

    def stop(self, timeout=10.0):
        """SIGINT, wait, SIGKILL after ``timeout`` (:func:`zeppelin_swarm.processes.stop`);
        returns the exit status."""
        rc = processes.stop(self.popen, timeout)
        self._log.close()
        return rc


class Swarm:
    """A set of node processes started and stopped together (a context manager).

    ``stop()`` interrupts every process first and then waits for each, so that shutdown runs in
    parallel; it returns ``{label: exit status}``. Leaving the ``with`` block stops whatever is
    still running (and kills it when it does not exit).
    """

    def __init__(self, domain_id, log_dir):
        self.domain_id, self.log_dir = domain_id, Path(log_dir)
        self.procs = {}

    def start(self, label, node, *ros_args, netns=None):
        proc = NodeProcess(node, list(ros_args), self.domain_id, self.log_dir, label, netns)
        self.procs[label] = proc
        return proc

    def stop(self, labels=None, timeout=15.0):
        chosen = [self.procs.pop(k) for k in (labels or list(self.procs)) if k in self.procs]
        codes = processes.stop_all([proc.popen for proc in chosen], timeout)
        for proc in chosen:
            proc._log.close()
        return {proc.label: rc for proc, rc in zip(chosen, codes)}

    def check_running(self):
        """Raise with the log of any process that has exited early."""
        for proc in self.procs.values():
            if not proc.alive():
                raise AssertionError(f'{proc.label} exited early with status '
                                     f'{proc.popen.returncode}:\n' + proc.output()[-3000:])

    def logs(self):
        return '\n'.join(f'--- {p.label}\n{p.output()[-2000:]}' for p in self.procs.values())

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def by_stamp(row):
    """Sort key of a (stamp, sample) row: the stamp alone, since two samples may share one (a
    follower republishes its state between two vehicle measurements) and samples do not compare."""
    return row[0]


def report_figures(test, **figures):
    """Timing figures of a multi-process run (deadline misses, sample coverage, ...): benchmark
    output, not a pass/fail gate, since they drift with the host's load. Printed as one
    ``FIGURES {json}`` line and appended to ``results/test-figures.jsonl`` (or the file
    ``ZEPPELIN_TEST_FIGURES`` names) with the host's load average."""
    import json
    rec = dict(test=test, time=round(time.time(), 1), load=round(os.getloadavg()[0], 2),
               **figures)
    line = json.dumps(rec, default=float)
    print('FIGURES ' + line)
    path = Path(os.environ.get('ZEPPELIN_TEST_FIGURES', ROOT / 'results' / 'test-figures.jsonl'))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, 'a') as fh:
            fh.write(line + '\n')
    except OSError as exc:                  # a read-only checkout still runs its tests
        print(f'report_figures: cannot write {path}: {exc}')


def check_samples(t, t_from, t_to, min_samples, what):
    """Best-effort samples stamped ``t`` (sorted) over ``[t_from, t_to]``: more than
    ``min_samples`` are needed to judge the tail at all (asserted); how much of the window
    they cover is reported (:func:`report_figures`), not asserted: a CPU-starved probe misses
    some on a busy host (CI runs saw the last 0.6-1.2 s go missing)."""
    assert t.size > min_samples, f'{what}: {t.size} state samples, too few to judge the tail'
    return dict(samples=int(t.size), missing_start_s=float(t[0] - t_from),
                missing_end_s=float(t_to - t[-1]))


def wait_until(condition, timeout, what, swarm=None, poll=0.01):
    """Poll ``condition()`` until true; fail naming ``what`` after ``timeout`` seconds.

    A deadline, not a sleep: returns as soon as the condition holds. When ``swarm`` is given, a
    process that died meanwhile fails the wait at once with its log.
    """
    deadline = time.monotonic() + timeout
    while True:
        if condition():
            return
        if swarm is not None:
            swarm.check_running()
        if time.monotonic() > deadline:
            logs = swarm.logs() if swarm is not None else ''
            raise AssertionError(f'timed out after {timeout} s waiting for {what}\n{logs}')
        time.sleep(poll)


class Probe:
    """The test's own DDS node on the test's domain: records topics, publishes injected messages.

    Use inside ``monkeypatch``-free code: the domain and the discovery are set in
    ``os.environ`` for the lifetime of the probe and restored by :meth:`close`. Discovery is
    on loopback, or as ``cyclonedds_uri`` says (the config of rclpy processes on the domain),
    or by multicast on the segment with ``subnet=True`` (a probe made on a test host,
    :meth:`hosts.Hosts.entered`).
    """

    def __init__(self, domain_id, name='probe', cyclonedds_uri=None, subnet=False):
        keys = ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS',
                'CYCLONEDDS_URI', 'ZEPPELIN_BACKEND')
        self._saved = {k: os.environ.get(k) for k in keys}
        for key, value in self._saved.items():
            os.environ.pop(key, None)
        os.environ.update(ROS_DOMAIN_ID=str(domain_id), ZEPPELIN_BACKEND='dds')
        if cyclonedds_uri:          # the discovery config of rclpy processes on the domain
            os.environ['CYCLONEDDS_URI'] = cyclonedds_uri
        elif subnet:
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
        else:
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        self.node = node_api.create_node(name, ['--ros-args'])
        self.samples = {}

    def record(self, topic, type_name, qos='default'):
        """Keep every sample of ``topic`` as ``(receive time, msg)`` in ``self.samples[topic]``."""
        store = self.samples.setdefault(topic, [])
        return self.node.subscription(topic, type_name,
                                      lambda msg: store.append((time.time(), msg)), qos)

    def publisher(self, topic, type_name, qos='default'):
        return self.node.publisher(topic, type_name, qos)

    def spin_once(self, timeout_s=0.01):
        """Run the probe's ready callbacks, waiting up to ``timeout_s``."""
        node_api.spin_once(self.node, timeout_s)

    def spin_until(self, condition, timeout, what, swarm=None):
        """Run the probe's callbacks until ``condition()`` (see :func:`wait_until`)."""
        def step():
            node_api.spin_once(self.node, 0.01)
            return condition()
        wait_until(step, timeout, what, swarm, poll=0.0)

    def spin_for(self, seconds, swarm=None):
        """Record for ``seconds`` of measurement (a measurement window, not a readiness wait)."""
        end = time.monotonic() + seconds
        self.spin_until(lambda: time.monotonic() >= end, seconds + 5, 'the measurement window',
                        swarm)

    def close(self):
        self.node.destroy()
        for key, value in self._saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def fly_with_fault(flight, fault, time_limit):
    """Start ``flight`` (a :class:`~zeppelin_swarm.tools.swarm_run.SwarmFlight`), run
    ``fault()`` on a thread of its own (it waits for its moment in the logs, then stalls,
    kills or restarts processes) while the flight flies for at most ``time_limit`` s, and
    stop every process; returns ``(logs {label: text}, exit codes {label: status})``."""
    import threading
    with flight:
        flight.start()
        worker = threading.Thread(target=fault, daemon=True)
        worker.start()
        flight.fly(time_limit=time_limit)
        worker.join(timeout=1.0)
        logs = {k: flight.output(k) for k in flight.procs}
        codes = flight.stop()
    return logs, codes


def fly_swarm(path, out, domain, **kw):
    """Fly the mission ``path`` as processes on this host (``SwarmFlight(**kw)``), scored from
    its recording; returns ``codes, rec, metrics, sc, watch, counts, spread, mcap``."""
    from zeppelin_swarm.tools.replay import read_recording
    from zeppelin_swarm.tools.swarm_run import SwarmFlight, planner_counts
    with SwarmFlight(path, out, domain, log=lambda text: None, **kw) as flight:
        flight.start()
        watch = flight.fly()
        codes = flight.stop()
    rec = read_recording(flight.mcap)                 # the scenario attached to the recording
    return dict(codes=codes, rec=rec, metrics=rec.metrics(), sc=flight.sc, watch=watch,
                counts=planner_counts(flight.timing()), spread=rec.leader_spread(), hosts=None,
                log='', mcap=Path(flight.mcap))


_LOSSLESS = {}
#: the session's one lossless mission flight: Scenario 2 (square -> line -> square through the
#: corridor), the richer of the paper's two (its formation votes and switches cross hosts too)
LOSSLESS = ROOT / 'config/scenarios/paper_scenario2.yaml'


def lossless_flight(tmp_path_factory):
    """:data:`LOSSLESS` flown once per test session, for ``test_swarm``'s assertions on a
    flight of 12 node processes and ``test_hosts``' on one across hosts: where network
    namespaces can be made, across three test hosts (agents 1-2 and the recorder on host 1,
    agent 3 on host 2, agent 4 on host 3: ``zeppelin-swarm swarm --host`` run on host 1, so
    every peer message, reference and state between them crosses the bridge), else on this
    host. Returns :func:`fly_swarm`'s keys, ``hosts`` (the netns of agents 3 and 4, or None)
    and ``log`` (the command's output; '' on one host)."""
    if 'flight' not in _LOSSLESS:
        from hosts import Hosts, hosts_missing
        tmp = tmp_path_factory.mktemp('lossless')
        if hosts_missing() is None:
            _LOSSLESS['flight'] = _fly_across_hosts(Hosts('zs1f', net='10.232.0'), LOSSLESS,
                                                    tmp)
        else:
            _LOSSLESS['flight'] = fly_swarm(LOSSLESS, tmp, 70)
    return _LOSSLESS['flight']


def start_swarm_across(hosts, scenario, domain, tmp_path, links=False):
    """``zeppelin-swarm swarm SCENARIO`` on host 1 of ``hosts`` (up, 3 hosts) with agent 3 on
    host 2 and agent 4 on host 3 (``links``: every process with the Cyclone timing for lossy
    links, ``ZEPPELIN_LINKS=1``); returns ``(out dir, log path, process)``."""
    import sys
    out, log = tmp_path / 'flight', tmp_path / 'swarm.log'
    cmd = hosts.command(1, [sys.executable, '-m', 'zeppelin_swarm.cli', 'swarm', str(scenario),
                            '--domain', domain, '--out', out, '--json', out / 'm.json',
                            '--host', f'3={hosts.prefix}-2', '--host', f'4={hosts.prefix}-3'])
    env = processes.node_env(domain)
    if links:
        env['ZEPPELIN_LINKS'] = '1'
    return out, log, processes.start(cmd, env, open(log, 'wb'), cwd=ROOT)


def _fly_across_hosts(hosts, scenario, tmp):
    import json
    from zeppelin_swarm.scenario.mission import load_mission
    from zeppelin_swarm.tools.replay import read_recording
    from zeppelin_swarm.tools.swarm_run import planner_counts, read_timing
    hosts.up(3)
    where = {3: f'{hosts.prefix}-2', 4: f'{hosts.prefix}-3'}
    try:
        out, log, proc = start_swarm_across(hosts, scenario, 70, tmp)
        rc = processes.wait_or_kill(proc, timeout=400)
    finally:
        hosts.down()
    text = log.read_text(errors='replace')
    if not (out / 'm.json').exists():
        raise RuntimeError(f'zeppelin-swarm swarm across hosts exited {rc} without its JSON:\n'
                           + text[-4000:])
    m = json.loads((out / 'm.json').read_text())
    rec = read_recording(out / 'flight.mcap')
    sc = load_mission(scenario)
    return dict(codes=m['exit_codes'], rec=rec, metrics=rec.metrics(), sc=sc,
                watch=m['watched'], counts=planner_counts(read_timing(out / 'logs', sc.ids)),
                spread=rec.leader_spread(), hosts=where, log=text, rc=rc, mcap=out / 'flight.mcap')


def jazzy_missing(tools=()):
    """Why tests needing a real ROS 2 Jazzy cannot run in this process (None when they can):
    rclpy and a generated message package must import (with the numpy they were built with),
    and every command of ``tools`` (e.g. ``ros2``, ``colcon``) must be on PATH."""
    import shutil
    try:
        import rclpy  # noqa: F401
        import std_msgs.msg  # noqa: F401
    except Exception as exc:    # noqa: BLE001 - ImportError, or a numpy ABI mismatch
        first = (str(exc).strip().splitlines() or [''])[0][:120]
        return (f'no usable rclpy here ({type(exc).__name__}: {first}): run with the Python of '
                'a sourced ROS 2 Jazzy, e.g. source /root/ros2_jazzy/env.sh (README, Jazzy)')
    for tool in tools:
        if shutil.which(tool) is None:
            return f'{tool} is not on PATH: source a ROS 2 Jazzy (README, Jazzy section)'
    return None


#: A fault flight of issue 15 (50-80 s each on a 2-core host): run by ./scripts/test.sh;
#: ZEPPELIN_FAULT_FLIGHTS=0 leaves them out of a quicker run by hand, with this reason.
fault_flight = pytest.mark.skipif(os.environ.get('ZEPPELIN_FAULT_FLIGHTS') == '0', reason=(
    'ZEPPELIN_FAULT_FLIGHTS=0 leaves the fault flights out (the suite runs them: unset it)'))


def recording_channels(path):
    """``{topic: (type, schema text, type hash, [(reliability, durability) per offer])}`` of an
    MCAP recording: what ``ros2 bag`` and Foxglove know a topic by."""
    import yaml
    from mcap.reader import make_reader
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    out = {}
    for ch in summary.channels.values():
        schema = summary.schemas[ch.schema_id]
        offers = yaml.safe_load(ch.metadata['offered_qos_profiles'])
        out[ch.topic] = (schema.name, schema.data.decode(), ch.metadata['topic_type_hash'],
                         sorted({(o['reliability'], o['durability']) for o in offers}))
    return out
