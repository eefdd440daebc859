"""Cyclone DDS discovery configuration from the ROS 2 environment variables.

ROS 2 Jazzy reads ``ROS_DOMAIN_ID`` (default 0), ``ROS_AUTOMATIC_DISCOVERY_RANGE`` (``SUBNET``
by default, ``LOCALHOST``, ``OFF``, ``SYSTEM_DEFAULT``) and ``ROS_STATIC_PEERS`` (``;``-separated
addresses). ``rmw_cyclonedds_cpp`` turns them into Cyclone settings; the DDS backend does the
same by generating the Cyclone XML below (``ROS2_WIRE.md``, "Discovery"):

- ``LOCALHOST``: interface ``lo``, no multicast, participant index ``auto`` (up to
  ``ZEPPELIN_MAX_PARTICIPANTS``, default 100, participants per host and domain) and unicast peer
  ``127.0.0.1`` plus the static peers. This is what the machines of this project need (no
  multicast on ``lo``): tests and scripts set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``.
- ``OFF``: as ``LOCALHOST`` but only the static peers are contacted.
- ``SUBNET`` / ``SYSTEM_DEFAULT`` / unset: Cyclone's own defaults (multicast on the default
  interface), plus the static peers when there are any — as on a ROS 2 machine.

``CYCLONEDDS_URI`` (files and XML fragments, ``,``-separated) comes after that fragment, as in
``rmw_cyclonedds_cpp`` (``rmw_node.cpp``, ``check_create_domain``): Cyclone merges them in order,
later settings win.

:data:`LINKS` (``cyclonedds_links.xml`` beside this module) is the Cyclone timing for the swarm's
links: fast repair of lost samples (docs/middleware.md, "Lossy links"). With
``ZEPPELIN_LINKS=1`` :func:`localhost_env` puts it in ``CYCLONEDDS_URI`` of every process that
the package's tools start, whichever backend (rclpy's rmw_cyclonedds_cpp reads the same
variable); ``python -m zeppelin_swarm.ros.discovery --links`` prints its URI for a shell. It is
not the default: its heartbeats cost CPU on a loaded host (the fresh-clone suite's lossless
three-host flight missed 56 and 90 deadlines with it, none before).
"""
import os
import sys
from pathlib import Path

__all__ = ['domain_id', 'discovery_range', 'cyclone_config', 'localhost_env', 'LINKS',
           'links_uri']

#: The Cyclone settings for lossy links (heartbeat and NACK timing only, nothing on the wire).
LINKS = Path(__file__).resolve().with_name('cyclonedds_links.xml')


def links_uri():
    """``file://`` URI of :data:`LINKS`, for ``CYCLONEDDS_URI``."""
    return LINKS.as_uri()

_RANGES = ('SUBNET', 'LOCALHOST', 'OFF', 'SYSTEM_DEFAULT')


def domain_id(env=None):
    """``ROS_DOMAIN_ID`` as an int (0 when unset); a bad value is a ValueError naming it."""
    env = os.environ if env is None else env
    text = env.get('ROS_DOMAIN_ID', '').strip()
    if not text:
        return 0
    if not text.isdigit() or int(text) > 232:
        raise ValueError(f'ROS_DOMAIN_ID: expected an integer 0..232, got {text!r}')
    return int(text)


def discovery_range(env=None):
    env = os.environ if env is None else env
    value = env.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').strip().upper() or 'SUBNET'
    if value not in _RANGES:
        raise ValueError(f'ROS_AUTOMATIC_DISCOVERY_RANGE: expected one of {", ".join(_RANGES)}, '
                         f'got {value!r}')
    return value


def _static_peers(env):
    return [p.strip() for p in env.get('ROS_STATIC_PEERS', '').split(';') if p.strip()]


def _is_loopback(addr):
    return addr in ('localhost', '::1') or addr.startswith('127.')


def _sets_interfaces(uri):
    """Whether the ``CYCLONEDDS_URI`` files or fragments choose the network interfaces (Cyclone
    refuses an interface selected twice, so the generated ``lo`` is left out then)."""
    for item in (part.strip() for part in uri.split(',')):
        text = item
        if not item.startswith('<'):
            path = Path(item[len('file://'):] if item.startswith('file://') else item)
            try:
                text = path.read_text(errors='replace')
            except OSError:
                continue
        if '<Interfaces' in text or 'NetworkInterfaceAddress' in text:
            return True
    return False


def cyclone_config(env=None):
    """The Cyclone configuration for the environment: the discovery fragment of the ROS_*
    variables (if any), then ``CYCLONEDDS_URI`` (if set), ``,``-separated as Cyclone reads
    them; None when neither (Cyclone's defaults)."""
    env = os.environ if env is None else env
    parts = [_discovery_xml(env), env.get('CYCLONEDDS_URI', '').strip()]
    return ','.join(p for p in parts if p) or None


def _discovery_xml(env):
    rng, peers = discovery_range(env), _static_peers(env)
    if rng in ('SUBNET', 'SYSTEM_DEFAULT') and not peers:
        return ''
    general = ''
    if rng in ('LOCALHOST', 'OFF'):
        if rng == 'LOCALHOST':
            peers = ['127.0.0.1'] + [p for p in peers if p != '127.0.0.1']
        if all(_is_loopback(p) for p in peers) and not _sets_interfaces(
                env.get('CYCLONEDDS_URI', '')):
            general = '<Interfaces><NetworkInterface name="lo"/></Interfaces>'
        general += '<AllowMulticast>false</AllowMulticast>'
    max_index = int(env.get('ZEPPELIN_MAX_PARTICIPANTS', '100'))
    peer_xml = ''.join(f'<Peer address="{p}"/>' for p in peers)
    return ('<CycloneDDS><Domain Id="any">'
            f'<General>{general}</General>'
            '<Discovery><ParticipantIndex>auto</ParticipantIndex>'
            f'<MaxAutoParticipantIndex>{max_index}</MaxAutoParticipantIndex>'
            f'<Peers>{peer_xml}</Peers></Discovery>'
            '</Domain></CycloneDDS>')


def localhost_env(domain, base=None):
    """A copy of ``base`` (default ``os.environ``) set for loopback discovery on ``domain``.

    For tests and scripts that start nodes as separate processes: ``CYCLONEDDS_URI`` is
    :data:`LINKS` alone with ``ZEPPELIN_LINKS=1`` in ``base``, else unset (a URI of ``base`` is
    dropped either way).
    """
    env = dict(os.environ if base is None else base)
    env.update(ROS_DOMAIN_ID=str(int(domain)), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1')
    env.pop('CYCLONEDDS_URI', None)
    if env.get('ZEPPELIN_LINKS', '').strip() == '1':
        env['CYCLONEDDS_URI'] = links_uri()
    return env


if __name__ == '__main__':
    # --links: the URI of LINKS; else the Cyclone configuration of this environment
    print(links_uri() if sys.argv[1:] == ['--links'] else cyclone_config() or '')
