"""Scenario files: their schemas and parsers, one module per ``kind``.

- ``kind: consensus`` (Sections 2-3): :mod:`zeppelin_swarm.scenario.consensus`
  (:class:`~zeppelin_swarm.scenario.consensus.Scenario`);
- ``kind: mission`` (Sections 4/5): :mod:`zeppelin_swarm.scenario.mission`
  (:class:`~zeppelin_swarm.scenario.mission.MissionScenario`).

:func:`load` reads either and returns the frozen scenario; its ``kind`` attribute says which.
"""
from ..config import load_yaml
from ..errors import ZeppelinError
from .consensus import Scenario, parse_scenario
from .mission import MissionScenario, parse_mission

__all__ = ['KINDS', 'load', 'kind_of', 'Scenario', 'MissionScenario']

#: ``kind`` -> parser of a loaded :class:`~zeppelin_swarm.config.Section`.
KINDS = {'consensus': parse_scenario, 'mission': parse_mission}


def load(path, kinds=None):
    """Read the scenario file at ``path``: a consensus :class:`Scenario` or a
    :class:`MissionScenario`, by its ``kind`` key (``kinds``: the ones accepted; default all).

    Raises ScenarioError naming the file and key on any problem.
    """
    doc = load_yaml(path)
    allowed = tuple(KINDS) if kinds is None else tuple(kinds)
    return KINDS[doc.string('kind', choices=allowed)](doc)


def kind_of(path):
    """The ``kind`` of the file at ``path``, or None when it cannot be read (the parser then
    reports the problem)."""
    try:
        return load_yaml(path).string('kind', '')
    except (ZeppelinError, OSError):
        return None
