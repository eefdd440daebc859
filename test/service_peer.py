"""A node serving two services through the node API (either backend), for the service tests
(run as a script).

``/t/takeoff`` (zeppelin_swarm_msgs/srv/Takeoff) refuses a height that is not positive, with a
reason; ``/t/trigger`` (std_srvs/srv/Trigger) answers ``trigger #k``. At exit it prints the
number of requests served and of bad requests dropped. With the argument ``call:NAME`` (before
``--ros-args``) it instead calls the Trigger service NAME three times, prints each answer and
exits.
"""
import sys

from zeppelin_swarm.ros import node_api


def call(node, name):
    cli = node.client(name, 'std_srvs/srv/Trigger')
    if not cli.wait_for_service(60.0):
        print(f'no service {name}', flush=True)
        return 1
    for _ in range(3):
        reply = cli.call(cli.Request(), timeout_s=10.0)
        print(f'reply: {reply.success} {reply.message}', flush=True)
    return 0


def main():
    node = node_api.create_node('peer', sys.argv[1:])
    target = next((a[5:] for a in node.user_args if a.startswith('call:')), None)
    if target:
        try:
            return call(node, target)
        finally:
            node.destroy()
    count = [0]

    def takeoff(req, resp):
        if not req.height > 0:
            resp.success, resp.message = False, f'height must be > 0 m, got {req.height:g}'
        else:
            resp.success, resp.message = True, f'climbing to {req.height:g} m'
        return resp

    def trigger(req, resp):
        count[0] += 1
        resp.success, resp.message = True, f'trigger #{count[0]}'
        return resp

    served = [0]

    def counted(handler):
        def run(req, resp):
            served[0] += 1
            return handler(req, resp)
        return run

    node.service('takeoff', 'zeppelin_swarm_msgs/srv/Takeoff', counted(takeoff))
    node.service('trigger', 'std_srvs/srv/Trigger', counted(trigger))
    node.logger.info(f'serving ({node.backend})')
    node_api.spin(node)
    print(f'served {served[0]}, rejected {node.rejected_count()}', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
