"""The ``zeppelin-swarm`` command: one sub-command per job, each in the module that owns it.

Sub-commands are imported lazily so that ``zeppelin-swarm simulate`` never loads DDS and
``zeppelin-swarm topic`` never loads cvxpy. Each entry is ``'module:function'``; the function
takes the remaining argv and returns an exit status.
"""
import importlib
import sys

from .errors import ZeppelinError

__all__ = ['main', 'COMMANDS']

COMMANDS = {
    'simulate': ('zeppelin_swarm.tools.consensus_cli:simulate_main',
                 'run a kind: consensus scenario in-process (Sections 2-3)'),
    'tune': ('zeppelin_swarm.tools.consensus_cli:tune_main',
             'choose epsilon for a consensus scenario and print the search'),
    'mission': ('zeppelin_swarm.tools.mission_cli:mission_main',
                'fly a kind: mission scenario in one process (Section 4)'),
    'maps': ('zeppelin_swarm.tools.maps_cli:maps_main',
             'write a random feasible mission map (wall, clutter, zigzag, forest)'),
    'region': ('zeppelin_swarm.tools.mission_cli:region_main',
               'compute one IRIS region of a mission map from a seed point'),
    'topic': ('zeppelin_swarm.ros.topic_cli:main',
              'list, echo and measure topics over DDS without ROS 2'),
    'node': ('zeppelin_swarm.ros.topic_cli:node_main',
             'list the nodes over DDS without ROS 2 (as ros2 node list)'),
    'record': ('zeppelin_swarm.ros.recording:record_main',
               'record topics to an MCAP file'),
    'plot': ('zeppelin_swarm.tools.replay:plot_main',
             'draw a mission recording (MCAP)'),
    'swarm': ('zeppelin_swarm.tools.swarm_cli:swarm_main',
              'fly a mission as separate processes over DDS; record, score and plot it'),
    'view': ('zeppelin_swarm.tools.view:view_main',
             'a live view of the flight: a local web page and a Foxglove WebSocket'),
    'ops': ('zeppelin_swarm.tools.ops_cli:main',
            'take off, land, emergency-stop; start, pause, resume, abort the mission'),
    'container': ('zeppelin_swarm.nodes.container:main',
                  'run several nodes in one process (--node NAME [--ros-args ...] ...)'),
    'bench': ('zeppelin_swarm.tools.bench:main', 'run a benchmark and print JSON'),
}


def _usage():
    lines = ['usage: zeppelin-swarm COMMAND [ARGS...]', '', 'commands:']
    lines += [f'  {name:<10} {help_}' for name, (_, help_) in COMMANDS.items()]
    lines += ['', "'zeppelin-swarm COMMAND --help' describes one command."]
    return '\n'.join(lines)


def load(target):
    """Import ``'module:function'`` and return the function."""
    module_name, func_name = target.split(':')
    return getattr(importlib.import_module(module_name), func_name)


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ('-h', '--help'):
        print(_usage(), file=sys.stdout if argv else sys.stderr)
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f'zeppelin-swarm: unknown command {name!r}\n\n{_usage()}', file=sys.stderr)
        return 2
    try:
        return int(load(COMMANDS[name][0])(rest) or 0)
    except ZeppelinError as exc:
        print(f'zeppelin-swarm {name}: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
