"""``python -m zeppelin_swarm.nodes.scenario_ids [--describe] FILE``: the agents of a scenario,
for ``scripts/run_agent.sh`` and ``run_swarm.sh``.

Without ``--describe``: the agent ids (a consensus file's followers, a mission file's agents) on
one line. With ``--describe``: ``KIND RATE ID...`` on one line, KIND ``consensus`` or
``mission``, RATE the mission's ``control.rate_hz`` (the follower and plant rate the mission
simulator uses) or ``-`` for a consensus file. A bad file prints one line naming the problem
and exits 2.
"""
import sys

from .. import scenario
from ..errors import ZeppelinError

__all__ = ['describe', 'main']


def describe(path):
    """``(kind, control rate [Hz] or None, ids)`` of the scenario at ``path``."""
    sc = scenario.load(path)
    if sc.kind == 'mission':
        return sc.kind, float(sc.control_rate), list(sc.ids)
    return sc.kind, None, [f.id for f in sc.followers]


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    full = bool(argv) and argv[0] == '--describe'
    if full:
        argv.pop(0)
    if len(argv) != 1:
        print('usage: python -m zeppelin_swarm.nodes.scenario_ids [--describe] SCENARIO',
              file=sys.stderr)
        return 2
    try:
        kind, rate, ids = describe(argv[0])
    except (ZeppelinError, OSError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    words = ([kind, '-' if rate is None else repr(rate)] if full else []) + [str(i) for i in ids]
    print(' '.join(words))
    return 0


if __name__ == '__main__':
    sys.exit(main())
