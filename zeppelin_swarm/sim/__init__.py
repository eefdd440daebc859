"""In-process simulators over the agents of :mod:`zeppelin_swarm.agent`: the consensus study
(:mod:`~zeppelin_swarm.sim.consensus`) and whole missions (:mod:`~zeppelin_swarm.sim.mission`).
Nothing here starts a process or reads a recording (that is :mod:`zeppelin_swarm.tools`)."""
