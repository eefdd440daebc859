"""``zeppelin-swarm ops takeoff|land|estop|start|pause|resume|abort``: call the swarm's
operation services (``docs/operations.md``) and print the answer.

``takeoff`` / ``land`` call ``/all/takeoff`` / ``/all/land`` with the ``--agents`` as the
agent mask; ``estop`` calls ``/all/emergency_stop``, or with ``--agents`` each
``/uavN/emergency_stop`` directly (no ``ops`` node needed); the mission verbs call
``/all/<verb>``. Exit status: 0 done, 1 refused (the reason is printed), 2 bad arguments,
3 no such service or no answer within ``--timeout``.
"""
import argparse
import sys

from ..agent.ops import agent_mask
from ..ros import node_api
from ..ros.topics import SERVICES

__all__ = ['main', 'VERBS']

#: verb -> (service, type)
VERBS = {verb: (f'/all/{name}', SERVICES[name]) for verb, name in (
    ('takeoff', 'takeoff'), ('land', 'land'), ('estop', 'emergency_stop'), ('start', 'start'),
    ('pause', 'pause'), ('resume', 'resume'), ('abort', 'abort'))}


def _agents(text):
    ids = []
    for item in text.split(','):
        if not item.strip().isdigit() or not 1 <= int(item) <= 32:
            raise argparse.ArgumentTypeError(f'{item!r} is not an agent id 1..32')
        ids.append(int(item))
    return sorted(set(ids))


def _parser():
    p = argparse.ArgumentParser(prog='zeppelin-swarm ops', description=__doc__.split('\n\n')[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('verb', choices=list(VERBS))
    p.add_argument('--agents', type=_agents, default=None,
                   help='comma-separated agent ids, e.g. 1,3 (default: every agent)')
    p.add_argument('--height', type=float, default=1.0, help='takeoff: height [m] (default 1)')
    p.add_argument('--duration', type=float, default=0.0,
                   help='takeoff/land: duration [s] (default 0: as fast as the limits allow)')
    p.add_argument('--timeout', type=float, default=10.0,
                   help='seconds to wait for the service and its answer (default 10)')
    return p


def main(argv=None):
    args = _parser().parse_args(sys.argv[1:] if argv is None else argv)
    if args.agents and args.verb in ('start', 'pause', 'resume', 'abort'):
        print(f'zeppelin-swarm ops: error: --agents does not apply to {args.verb} (the mission '
              'is swarm-wide)', file=sys.stderr)
        return 2
    node = node_api.create_node('ops_cli', ['--ros-args'])
    try:
        name, srv = VERBS[args.verb]
        calls = []
        if args.verb == 'estop' and args.agents:
            calls = [(f'/uav{i}/emergency_stop', srv, {}) for i in args.agents]
        else:
            fields = {}
            if args.verb in ('takeoff', 'land'):
                fields = dict(duration=args.duration, agent_mask=agent_mask(args.agents or []))
                if args.verb == 'takeoff':
                    fields['height'] = args.height
            calls = [(name, srv, fields)]
        clients = [(node.client(n, s), f) for n, s, f in calls]
        status = 0
        for cli, fields in clients:
            if not cli.wait_for_service(args.timeout):
                print(f'{cli.name}: no such service (is the ops node / the vehicle running on '
                      'this ROS_DOMAIN_ID?)', file=sys.stderr)
                status = 3
                continue
            try:
                reply = cli.call(cli.Request(**fields), timeout_s=args.timeout)
            except TimeoutError as exc:
                print(str(exc), file=sys.stderr)
                status = 3
                continue
            print(f'{cli.name}: {"ok" if reply.success else "refused"}: {reply.message}')
            if not reply.success and status == 0:
                status = 1
        return status
    finally:
        node.destroy()
