"""A DDS-backend node serving two services, for test_ros_services.py (run as a script).

``/t/takeoff`` (zeppelin_swarm_msgs/srv/Takeoff) refuses a height that is not positive, with a
reason; ``/t/trigger`` (std_srvs/srv/Trigger) answers ``trigger #k``. At exit it prints the
number of requests served and of bad requests dropped.
"""
import sys

from zeppelin_swarm.ros import node_api


def main():
    node = node_api.create_node('peer', sys.argv[1:])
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

    services = [node.service('takeoff', 'zeppelin_swarm_msgs/srv/Takeoff', takeoff),
                node.service('trigger', 'std_srvs/srv/Trigger', trigger)]
    node.logger.info('serving')
    node_api.spin(node)
    print(f'served {sum(s.served for s in services)}, rejected {node.rejected_count()}',
          flush=True)


if __name__ == '__main__':
    main()
