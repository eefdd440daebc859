<?xml version="1.0" encoding="UTF-8"?>
<!--
  Cyclone DDS timing for the swarm's links (zeppelin_swarm, docs/middleware.md "Lossy links").

  A reliable reader learns of a lost sample from the writer's next heartbeat (or next sample)
  and asks for it again after NackDelay. With Cyclone's defaults (heartbeats from every 100 ms,
  NackDelay 100 ms) a sample lost on a link is repaired 0.1-1 s later; the planners' rounds are
  20-40 ms long and a peer counts as lost after 1 s without news. Measured between two test
  hosts with 30 % of the packets dropped (scripts/hosts.sh loss), 1 kB at 4 Hz: latency p90
  0.45 s, p99 0.99 s, max 1.2 s with the defaults; p90 16 ms, p99 46 ms, max 67 ms with the
  settings below. They change only when heartbeats and NACKs go out, not what is on the wire:
  peers with other settings (a ros2 CLI with the defaults) interoperate. Heartbeats go out only
  while a writer has unacknowledged samples, so on a lossless link they cost next to nothing.

  Used by every process that zeppelin-swarm and the scripts start, on either backend: both read
  it from CYCLONEDDS_URI (the DDS backend as rmw_cyclonedds_cpp does: the ROS_* discovery
  settings first, then CYCLONEDDS_URI's files and fragments, later ones win).
-->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <Internal>
      <HeartbeatInterval min="1 ms" minsched="5 ms" max="50 ms">5 ms</HeartbeatInterval>
      <NackDelay>0 ms</NackDelay>
      <AutoReschedNackDelay>20 ms</AutoReschedNackDelay>
    </Internal>
  </Domain>
</CycloneDDS>
