"""Services on the DDS backend, as Jazzy's rmw_cyclonedds_cpp puts them on the wire
(``ROS2_WIRE.md``, "Services"; ``docs/middleware.md``): the sample layouts byte by byte, the
names and type names, the REP 2011 hashes of the halves in USER_DATA with the serviceid /
clientid pairing, ``ros_discovery_info``, reply matching by client_guid + seq, and a round trip
with a service in another OS process that refuses bad requests and survives undecodable ones.
Domains 120..124.
"""
import re
import struct
import sys
import time

import pytest

pytest.importorskip('cyclonedds')

from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds._clayer import ddspy_write  # noqa: E402

from zeppelin_swarm import processes  # noqa: E402
from zeppelin_swarm.ros import discovery, idl, msgdefs, node_api, typehash  # noqa: E402
from zeppelin_swarm.ros.dds_services import id_text  # noqa: E402
from zeppelin_swarm.ros.services import ServiceTimeout  # noqa: E402

from procs import ROOT  # noqa: E402

TAKEOFF = 'zeppelin_swarm_msgs/srv/Takeoff'
TRIGGER = 'std_srvs/srv/Trigger'


# -- bytes -----------------------------------------------------------------------------------
def test_trigger_request_bytes_as_rmw_sends_them():
    """Header {client_guid, seq} first in the body, then the one placeholder octet (ROS2_WIRE.md
    observed ros2 service call → 24 bytes with rmw's padding; the binding writes 21)."""
    Req = idl.service_wire_class('std_srvs/srv/Trigger_Request')
    assert Req.__idl_typename__ == 'std_srvs::srv::dds_::Trigger_Request_'
    guid = 0x972cde5e37181e78
    data = Req(client_guid=guid, seq=1).serialize()
    assert data == (bytes.fromhex('00010000') + struct.pack('<Qq', guid, 1) + b'\x00')
    observed = bytes.fromhex('00010000' '781e18375ede2c97' '0100000000000000' '00' '000000')
    got = Req.deserialize(observed)
    assert (got.client_guid, got.seq, got.structure_needs_at_least_one_member) == (guid, 1, 0)
    # the placeholder is an octet (types.byte), never types.uint8 (ROS2_WIRE.md "HAZARD")
    from cyclonedds.idl import types
    assert Req.__annotations__['structure_needs_at_least_one_member'] is types.byte


def test_trigger_response_bytes():
    Resp = idl.service_wire_class('std_srvs/srv/Trigger_Response')
    msg = 'pure cyclonedds trigger #1'
    data = Resp(client_guid=7, seq=1, success=True, message=msg).serialize()
    assert data[:4] == b'\x00\x01\x00\x00'
    assert struct.unpack_from('<Qq', data, 4) == (7, 1)
    assert data[20] == 1 and data[21:24] == b'\0\0\0'               # bool, then padding to 4
    assert struct.unpack_from('<I', data, 24)[0] == len(msg) + 1    # 0x1b, as observed
    assert data[28:28 + len(msg) + 1] == msg.encode() + b'\0'


def test_takeoff_request_layout():
    """Takeoff: height at body offset 16, duration at 24, agent_mask at 32, 40 bytes in all."""
    Req = idl.service_wire_class('zeppelin_swarm_msgs/srv/Takeoff_Request')
    assert Req.__idl_typename__ == 'zeppelin_swarm_msgs::srv::dds_::Takeoff_Request_'
    data = Req(client_guid=2**64 - 1, seq=2**40, height=1.25, duration=3.5,
               agent_mask=0b1010).serialize()
    body = data[4:]
    assert len(data) == 40
    assert struct.unpack_from('<Qq', body, 0) == (2**64 - 1, 2**40)
    assert struct.unpack_from('<d', body, 16)[0] == 1.25
    assert struct.unpack_from('<d', body, 24)[0] == 3.5
    assert struct.unpack_from('<I', body, 32)[0] == 0b1010
    # field order and types are the .srv's (the only definition)
    spec = msgdefs.load_service(TAKEOFF)
    assert [(f.name, str(f.type)) for f in spec.request.fields] == [
        ('height', 'float64'), ('duration', 'float64'), ('agent_mask', 'uint32')]
    assert [(f.name, str(f.type)) for f in spec.response.fields] == [
        ('success', 'bool'), ('message', 'string')]


def test_goto_request_nests_point():
    Req = idl.service_wire_class('zeppelin_swarm_msgs/srv/GoTo_Request')
    body = Req(client_guid=1, seq=1, goal=idl.struct_class('geometry_msgs/msg/Point')(
        x=1.0, y=2.0, z=3.0), duration=4.0).serialize()[4:]
    assert struct.unpack_from('<4d', body, 16) == (1.0, 2.0, 3.0, 4.0)


def test_service_type_names_and_hashes():
    assert idl.dds_type_name('std_srvs/srv/Empty_Response') == 'std_srvs::srv::dds_::Empty_Response_'
    assert msgdefs.ros_type_of_dds('std_srvs::srv::dds_::Trigger_Request_') == \
        'std_srvs/srv/Trigger_Request'
    # the half is hashed as the message it is, under its own name, with rosidl's placeholder
    desc = typehash.type_description('std_srvs/srv/Trigger_Request')['type_description']
    assert desc == {'type_name': 'std_srvs/srv/Trigger_Request', 'fields': [
        {'name': 'structure_needs_at_least_one_member',
         'type': {'type_id': 3, 'capacity': 0, 'string_capacity': 0, 'nested_type_name': ''}}]}
    ref = typehash.type_description('zeppelin_swarm_msgs/srv/GoTo_Request')
    assert [r['type_name'] for r in ref['referenced_type_descriptions']] == [
        'geometry_msgs/msg/Point']
    for half in ('std_srvs/srv/Trigger_Request', 'std_srvs/srv/Trigger_Response'):
        assert re.fullmatch(r'RIHS01_[0-9a-f]{64}', typehash.type_hash(half))


def test_bad_service_names_are_one_line_errors():
    with pytest.raises(msgdefs.MsgDefinitionError, match='expected a service type name'):
        msgdefs.split_service_name('std_srvs/msg/Trigger')
    with pytest.raises(msgdefs.MsgDefinitionError, match=r'no Nope\.srv'):
        msgdefs.load_service('std_srvs/srv/Nope')


def test_id_text_is_rmw_format():
    assert id_text(bytes([1, 0x10, 0x5e, 0x92, 4, 0xce, 7, 0x60, 0xd4, 0xfa, 0x9e, 0x17,
                          0, 0, 0, 8])) == ' 1.10.5e.92.4.ce.7.60.d4.fa.9e.17.0.0.0.8'


# -- in one process --------------------------------------------------------------------------
@pytest.fixture
def dds_node(monkeypatch):
    nodes = []

    def make(domain, name, ns='/t'):
        for k, v in discovery.localhost_env(domain, {}).items():
            monkeypatch.setenv(k, v)
        monkeypatch.setenv('ZEPPELIN_BACKEND', 'dds')
        node = node_api.create_node(name, ['--ros-args', '-r', f'__ns:={ns}'])
        nodes.append(node)
        return node

    yield make
    for n in reversed(nodes):
        n.destroy()


def test_seq_is_process_wide_and_replies_go_to_their_client(dds_node):
    """Two clients of one service: one seq counter; each gets only its own replies although
    both receive every reply; an async handler awaits another service; a handler that raises
    answers success=false; a blocking call inside a callback is refused."""
    node = dds_node(121, 'n')
    seen = []

    def echo(req, resp):
        seen.append((req.client_guid, req.seq))
        resp.success, resp.message = True, f'{req.height:g}'
        return resp

    def broken(req, resp):
        raise ValueError('boom')

    inner = node.client('echo', TAKEOFF)

    async def chained(req, resp):
        r = await inner.call_async(inner.Request(height=req.height * 2))
        resp.success, resp.message = r.success, 'via ' + r.message
        return resp

    node.service('echo', TAKEOFF, echo)
    node.service('chained', TAKEOFF, chained)
    node.service('broken', TRIGGER, broken)
    a, b = node.client('echo', TAKEOFF), node.client('/t/echo', TAKEOFF)
    c, d = node.client('chained', TAKEOFF), node.client('broken', TRIGGER)
    for cli in (a, b, c, d, inner):
        assert cli.wait_for_service(10.0)
    assert a.guid != b.guid
    fa, fb = a.call_async(a.Request(height=1.0)), b.call_async(b.Request(height=2.0))
    deadline = time.monotonic() + 10
    while not (fa.done() and fb.done()):
        assert time.monotonic() < deadline
        node_api.spin_once(node, 0.05)
    assert (fa.result().message, fb.result().message) == ('1', '2')
    assert (fa.result().client_guid, fb.result().client_guid) == (a.guid, b.guid)
    assert fb.result().seq == fa.result().seq + 1
    assert c.call(c.Request(height=1.5)).message == 'via 3'
    assert seen[-1][1] == seen[-2][1] + 2        # chained's request took a seq, then inner's
    r = d.call(d.Request())
    assert not r.success and 'ValueError: boom' in r.message
    with pytest.raises(TypeError, match='expected a std_srvs/srv/Trigger request'):
        d.call_async(a.Request())

    refused = []

    def tick():
        try:
            a.call(a.Request(height=1.0), timeout_s=0.1)
        except RuntimeError as exc:
            refused.append(str(exc))
        node.request_shutdown()

    node.timer(0.01, tick)
    node_api.spin(node)
    assert refused and 'await client.call_async' in refused[0]


def test_call_without_service_times_out(dds_node):
    node = dds_node(122, 'lonely')
    cli = node.client('nobody', TRIGGER)
    assert not cli.wait_for_service(0.2) and not cli.service_is_ready()
    with pytest.raises(ServiceTimeout, match='/t/nobody: no reply within 0.2 s'):
        cli.call(cli.Request(), timeout_s=0.2)


# -- between processes -----------------------------------------------------------------------
@pytest.mark.multiprocess
def test_round_trip_with_a_service_process(dds_node, tmp_path):
    """A service in another OS process: replies matched, a negative height refused with a
    reason, and it keeps serving; its endpoints
    carry serviceid (equal on both) and the halves' type hashes; ros_discovery_info lists them
    as rmw does (request reader among the readers, reply writer among the writers)."""
    from cyclonedds.sub import DataReader
    domain = 123
    log = tmp_path / 'peer.log'
    peer = processes.start([sys.executable, str(ROOT / 'test' / 'service_peer.py'),
                            '--ros-args', '-r', '__ns:=/t'], processes.node_env(domain),
                           log.open('wb'), cwd=ROOT)
    try:
        node = dds_node(domain, 'caller')
        ctx = node._ctx
        info_reader = DataReader(ctx.participant, ctx.topic(
            'ros_discovery_info', 'rmw_dds_common/msg/ParticipantEntitiesInfo'),
            qos=Qos(Policy.Reliability.Reliable(10**9), Policy.Durability.TransientLocal,
                    Policy.History.KeepLast(32)))
        takeoff, trigger = node.client('takeoff', TAKEOFF), node.client('trigger', TRIGGER)
        deadline = time.monotonic() + 30
        while not (takeoff.service_is_ready() and trigger.service_is_ready()):
            assert peer.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.01)
        ok = takeoff.call(takeoff.Request(height=1.5, duration=2.0), timeout_s=10)
        assert ok.success and ok.message == 'climbing to 1.5 m'
        bad = takeoff.call(takeoff.Request(height=-1.0), timeout_s=10)
        assert not bad.success and bad.message == 'height must be > 0 m, got -1'
        # (a structurally broken request cannot be sent: Cyclone's writer refuses it, -3)
        assert ddspy_write(takeoff._writer._ref, b'\x00\x01\x00\x00' + bytes(12)) < 0
        for k in range(1, 4):
            r = trigger.call(trigger.Request(), timeout_s=10)
            assert r.success and r.message == f'trigger #{k}'
        # USER_DATA pairing on the peer's endpoints
        (rq_reader,) = [takeoff._writer.get_matched_subscription_data(h)
                        for h in takeoff._writer.get_matched_subscriptions()]
        (rr_writer,) = [takeoff._reader.get_matched_publication_data(h)
                        for h in takeoff._reader.get_matched_publications()]
        assert rq_reader.topic_name == 'rq/t/takeoffRequest'
        assert rr_writer.topic_name == 'rr/t/takeoffReply'
        assert rq_reader.type_name == 'zeppelin_swarm_msgs::srv::dds_::Takeoff_Request_'
        assert rr_writer.type_name == 'zeppelin_swarm_msgs::srv::dds_::Takeoff_Response_'
        ud = [ep.qos[Policy.Userdata].data.decode() for ep in (rq_reader, rr_writer)]
        sid = [re.fullmatch(r'serviceid=([ 0-9a-f.]+);typehash=(RIHS01_[0-9a-f]{64});', u)
               for u in ud]
        assert all(sid) and sid[0].group(1) == sid[1].group(1), ud
        assert sid[0].group(2) == typehash.type_hash('zeppelin_swarm_msgs/srv/Takeoff_Request')
        assert sid[1].group(2) == typehash.type_hash('zeppelin_swarm_msgs/srv/Takeoff_Response')
        for ep in (rq_reader, rr_writer):
            assert ep.qos[Policy.Reliability] == Policy.Reliability.Reliable(
                max_blocking_time=ep.qos[Policy.Reliability].max_blocking_time)
            assert ep.qos[Policy.Durability] == Policy.Durability.Volatile
        # our client's own endpoints: one clientid on both
        own = [e.get_qos()[Policy.Userdata].data.decode()
               for e in (takeoff._writer, takeoff._reader)]
        cid = [re.match(r'clientid=([ 0-9a-f.]+);typehash=', u).group(1) for u in own]
        assert cid[0] == cid[1]
        # ros_discovery_info of the peer
        seen = {}
        while rq_reader.participant_key.bytes not in seen:
            assert time.monotonic() < deadline
            for sample in info_reader.take(32):
                seen[sample.gid.data] = sample
            time.sleep(0.01)
        (entry,) = seen[rq_reader.participant_key.bytes].node_entities_info_seq
        assert (entry.node_namespace, entry.node_name) == ('/t', 'peer')
        assert rq_reader.key.bytes in [g.data for g in entry.reader_gid_seq]
        assert rr_writer.key.bytes in [g.data for g in entry.writer_gid_seq]
    finally:
        rc = processes.stop(peer, timeout=15)
    out = log.read_text()
    assert rc == 0, out
    assert 'served 5, rejected' in out and 'Traceback' not in out, out
