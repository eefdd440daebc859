"""What orchestrates or reads flights, on top of every other layer: the multi-process flight
runner (:mod:`~zeppelin_swarm.tools.swarm_run`), recording replay
(:mod:`~zeppelin_swarm.tools.replay`), drawings (:mod:`~zeppelin_swarm.tools.plots`), the
``simulate``/``tune``/``mission``/``region`` commands and the benchmarks
(:mod:`~zeppelin_swarm.tools.bench`).
"""
