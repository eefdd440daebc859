"""The QoS profiles the nodes use, named once (``ROS2_WIRE.md``, "QoS equivalents").

============  ===========  ===============  ==========  =====================================
name          reliability  durability       history     ROS 2 equivalent
============  ===========  ===============  ==========  =====================================
``default``   reliable     volatile         keep last 10  ``rclpy.qos.qos_profile_system_default``
                                                        / ``QoSProfile(depth=10)``
``sensor``    best effort  volatile         keep last 5   ``qos_profile_sensor_data``
``latched``   reliable     transient local  keep last 1   latched topic (late joiners get the
                                                        last sample)
``gathered``  reliable     transient local  keep last 64  a latched topic that many nodes
                                         (writers 1)    publish once each (``/mission_starts``)
``newest``    best effort  volatile         keep last 1   ``sensor`` for a reader that wants only
                                                        the newest sample (the live view)
============  ===========  ===============  ==========  =====================================

``gathered`` is ``latched`` with a deeper history: a topic without keys is one instance, so a
keep-last-1 reader that joins late and is handed the last sample of N writers at once keeps
only one of them. Its writers and readers match ``latched`` ones both ways (depth is not a
matching policy); a reader of a gathered topic should use ``gathered``.

Peer protocol messages use ``default``; high-rate vehicle state uses ``sensor``; a subscriber
must use the same profile as the publisher (a reliable reader does not match a best-effort writer,
a transient-local reader does not match a volatile writer).
"""
from dataclasses import dataclass

__all__ = ['QosProfile', 'PROFILES', 'profile', 'INFINITE_NS']

#: DDS_INFINITY [ns]: a duration policy (deadline, lifespan, lease) that is absent or unset
INFINITE_NS = 2**63 - 1


@dataclass(frozen=True)
class QosProfile:
    """A QoS profile; ``depth`` is the history of readers, and of writers unless
    ``writer_depth`` is given."""
    name: str
    reliable: bool
    transient_local: bool
    depth: int
    writer_depth: int | None = None

    def history(self, writer):
        """The keep-last depth of a writer (``writer=True``) or a reader."""
        return self.writer_depth if writer and self.writer_depth is not None else self.depth


PROFILES = {
    'default': QosProfile('default', reliable=True, transient_local=False, depth=10),
    'sensor': QosProfile('sensor', reliable=False, transient_local=False, depth=5),
    'latched': QosProfile('latched', reliable=True, transient_local=True, depth=1),
    'gathered': QosProfile('gathered', reliable=True, transient_local=True, depth=64,
                           writer_depth=1),
    # matches sensor writers (depth is not a matching policy); a reader taking samples once
    # per tick (wake=False) then decodes one per tick, not the five sensor keeps
    'newest': QosProfile('newest', reliable=False, transient_local=False, depth=1),
}


def profile(qos):
    """The :class:`QosProfile` named ``qos`` (a profile passes through)."""
    if isinstance(qos, QosProfile):
        return qos
    try:
        return PROFILES[qos]
    except KeyError:
        raise ValueError(f'unknown QoS profile {qos!r}; one of: {", ".join(PROFILES)}') from None
