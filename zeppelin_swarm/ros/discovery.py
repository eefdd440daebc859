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

A user-given ``CYCLONEDDS_URI`` always wins: nothing is generated then.
"""
import os

__all__ = ['domain_id', 'discovery_range', 'cyclone_config', 'localhost_env']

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


def cyclone_config(env=None):
    """Cyclone XML for the environment, or None when Cyclone's defaults (or CYCLONEDDS_URI) apply."""
    env = os.environ if env is None else env
    if env.get('CYCLONEDDS_URI', '').strip():
        return None
    rng, peers = discovery_range(env), _static_peers(env)
    if rng in ('SUBNET', 'SYSTEM_DEFAULT') and not peers:
        return None
    general = ''
    if rng in ('LOCALHOST', 'OFF'):
        if rng == 'LOCALHOST':
            peers = ['127.0.0.1'] + [p for p in peers if p != '127.0.0.1']
        if all(_is_loopback(p) for p in peers):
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

    For tests and scripts that start nodes as separate processes.
    """
    env = dict(os.environ if base is None else base)
    env.update(ROS_DOMAIN_ID=str(int(domain)), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1')
    env.pop('CYCLONEDDS_URI', None)
    return env


if __name__ == '__main__':      # print the generated Cyclone XML (for CYCLONEDDS_URI)
    print(cyclone_config() or '')
