"""What both backends' services share: the request/response classes by service type name and
the guard every handler runs in.

A node serves and calls services with the same API on both backends (``docs/INTERFACES.md``,
"ros")::

    def on_takeoff(request, response):          # may also be ``async def`` and await calls
        response.success, response.message = False, 'not idle'
        return response

    node.service('takeoff', 'zeppelin_swarm_msgs/srv/Takeoff', on_takeoff)
    cli = node.client('/uav1/takeoff', 'zeppelin_swarm_msgs/srv/Takeoff')
    cli.wait_for_service(5.0)
    reply = cli.call(cli.Request(height=1.0), timeout_s=2.0)   # outside callbacks only
    reply = await cli.call_async(cli.Request(height=1.0))      # inside an async handler

The handler receives a fresh response with ROS defaults, fills it and returns it, as in rclpy.
A handler that raises is logged once per exception type and answered with ``success = False``
and the error in ``message`` (when the response has those fields): a bad request never ends the
node. Service names resolve like topic names (relative to the namespace, remapped).
"""
import importlib
import inspect

from .msgdefs import split_service_name
from .node_api import backend_name

__all__ = ['service_classes', 'srv_class', 'guarded', 'ServiceTimeout']


class ServiceTimeout(TimeoutError):
    """A blocking ``Client.call`` got no reply in time (names the service)."""


def srv_class(srv_type):
    """rclpy backend: the class colcon generates for ``srv_type`` (``pkg.srv.Name``)."""
    package, name = split_service_name(srv_type)
    return getattr(importlib.import_module(f'{package}.srv'), name)


def service_classes(srv_type):
    """``(Request, Response)`` classes of service ``srv_type`` (``'pkg/srv/Name'``) on this
    process's backend: rclpy's generated ``pkg.srv.Name.Request`` / ``.Response``, or the DDS
    wire structs (:func:`~zeppelin_swarm.ros.idl.service_wire_class`, with ``client_guid`` and
    ``seq`` first, which the DDS client and service fill themselves)."""
    package, name = split_service_name(srv_type)
    if backend_name() == 'rclpy':
        cls = srv_class(srv_type)
        return cls.Request, cls.Response
    from .idl import service_wire_class     # lazy: cyclonedds, which rclpy never needs
    return (service_wire_class(f'{package}/srv/{name}_Request'),
            service_wire_class(f'{package}/srv/{name}_Response'))


def guarded(node, service_name, handler):
    """``handler(request, response)`` as a coroutine function that never raises.

    The handler may be a plain function or a coroutine function; it returns the response (or
    None: the response it was given). An exception is logged once per (service, type) and
    answered with ``success = False`` and a one-line ``message``, when the response has them.
    """
    def failed(response, exc):
        node.warn_once(('service-error', service_name, type(exc).__name__),
                       f'service {service_name}: the handler raised {type(exc).__name__}: {exc} '
                       '(answered success=false; further ones are not logged)')
        if hasattr(response, 'success'):
            response.success = False
        if hasattr(response, 'message'):
            response.message = f'internal error: {type(exc).__name__}: {exc}'
        return response

    async def call(request, response):
        try:
            out = handler(request, response)
            if inspect.isawaitable(out):
                out = await out
        except Exception as exc:    # noqa: BLE001 - a handler's bug must not end the node
            return failed(response, exc)
        return response if out is None else out

    return call
