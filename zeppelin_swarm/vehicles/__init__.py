"""Links to vehicles: frame conversions, the bridge's actuator model, MAVLink and Crazyflie links.

Nothing here imports the middleware or message types: the ``bridge`` node in
:mod:`zeppelin_swarm.nodes.bridge` wires these objects to topics. ``frames`` and ``actuator``
are pure numpy; ``mavlink_link`` and ``standin_vehicle`` use pymavlink; ``crazyflie_link``
uses cflib.
"""
