#!/usr/bin/env bash
# Test hosts on this machine: network namespaces, each a "host" with its own address on one
# Ethernet segment (a Linux bridge in a switch namespace of its own, veth pairs to it), so a
# swarm can be spread over several hosts and links can be cut or made lossy. Needs root and
# `ip netns`. Every address lives inside the namespaces made here (10.231.0.0/24 by default),
# nothing is added to the machine's own network.
#
#   scripts/hosts.sh up N [PREFIX]       make hosts PREFIX-1 .. PREFIX-N (10.231.0.1 .. .N) and
#                                        the switch PREFIX-sw; prints one line per host
#   scripts/hosts.sh down [PREFIX]       remove them (the veth pairs go with them)
#   scripts/hosts.sh exec I [PREFIX] -- CMD...   run CMD on host I
#   scripts/hosts.sh cut I [PREFIX]      take host I's link down (a partition); heal: up again
#   scripts/hosts.sh heal I [PREFIX]
#   scripts/hosts.sh loss I P [PREFIX]   drop a fraction P (0..1) of the packets host I receives
#                                        (iptables -m statistic; P = 0 removes the rule)
# PREFIX defaults to zhost; ZEPPELIN_HOSTS_NET (default 10.231.0) sets the /24 used.
# DDS across these hosts: multicast discovery works on the segment
# (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET), or unicast with ROS_STATIC_PEERS (docs/middleware.md,
# "Many machines").
set -euo pipefail
usage() { sed -n '2,19p' "$0" | sed 's/^# \{0,1\}//' >&2; exit 2; }
[ $# -ge 1 ] || usage
cmd=$1; shift
NET=${ZEPPELIN_HOSTS_NET:-10.231.0}
fail() { echo "hosts.sh: $*" >&2; exit 2; }
need_root() { [ "$(id -u)" = 0 ] || fail "needs root (network namespaces)"; }
is_int() { [[ "$1" =~ ^[0-9]+$ ]]; }

case "$cmd" in
up)
    [ $# -ge 1 ] && is_int "$1" && [ "$1" -ge 1 ] && [ "$1" -le 200 ] \
        || fail "up: expected a number of hosts 1..200, got '${1:-}'"
    n=$1; p=${2:-zhost}; need_root
    ip netns add "$p-sw"
    ip -n "$p-sw" link set lo up
    ip -n "$p-sw" link add br0 type bridge
    ip -n "$p-sw" link set br0 up
    for i in $(seq 1 "$n"); do
        h="$p-$i"
        ip netns add "$h"
        ip -n "$h" link set lo up
        ip -n "$h" link add eth0 type veth peer name "port$i" netns "$p-sw"
        ip -n "$p-sw" link set "port$i" master br0 up
        ip -n "$h" addr add "$NET.$i/24" dev eth0
        ip -n "$h" link set eth0 up
        ip -n "$h" route add 224.0.0.0/4 dev eth0     # multicast (DDS discovery) on the segment
        echo "$h $NET.$i"
    done
    ;;
down)
    p=${1:-zhost}; need_root
    for ns in $(ip netns list | awk '{print $1}'); do
        case "$ns" in "$p-sw"|"$p"-[0-9]*) ip netns delete "$ns" ;; esac
    done
    ;;
exec)
    is_int "${1:-}" || fail "exec: expected a host number, got '${1:-}'"
    i=$1; shift; p=zhost
    if [ "${1:-}" != "--" ]; then p=$1; shift; fi
    [ "${1:-}" = "--" ] || fail "exec: expected -- before the command"
    shift
    exec ip netns exec "$p-$i" "$@"
    ;;
cut|heal)
    is_int "${1:-}" || fail "$cmd: expected a host number, got '${1:-}'"
    p=${2:-zhost}; need_root
    ip -n "$p-sw" link set "port$1" "$([ "$cmd" = cut ] && echo down || echo up)"
    ;;
loss)
    is_int "${1:-}" || fail "loss: expected a host number, got '${1:-}'"
    [[ "${2:-}" =~ ^(0(\.[0-9]+)?|1(\.0+)?)$ ]] || fail "loss: expected a fraction 0..1, got '${2:-}'"
    i=$1; prob=$2; p=${3:-zhost}; need_root
    command -v iptables >/dev/null || fail "loss: iptables is not installed (apt install iptables)"
    ip netns exec "$p-$i" iptables -F INPUT
    if [ "$prob" != 0 ] && [ "$prob" != 0.0 ]; then
        ip netns exec "$p-$i" iptables -A INPUT -i eth0 -m statistic --mode random \
            --probability "$prob" -j DROP
    fi
    ;;
*) usage ;;
esac
