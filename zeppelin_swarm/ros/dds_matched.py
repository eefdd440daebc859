"""How many and which DDS endpoints a writer or reader is matched with, race-free.

The cyclonedds binding's ``get_matched_subscriptions()`` / ``get_matched_publications()``
count, allocate, then fill, and raise IndexError when an endpoint matches in between (a plant
crashed so in ``publish`` when the swarm watcher subscribed to its state mid-flight).
"""
from cyclonedds.core import DDSException
from cyclonedds.pub import DataWriter

__all__ = ['matched_count', 'matched_handles']


def matched_count(entity):
    """Number of endpoints matched by a writer (its readers) or a reader (its writers): the
    binding's count alone, no list."""
    call = (entity._get_matched_subscriptions if isinstance(entity, DataWriter)
            else entity._get_matched_publications)
    n = call(entity._ref, None, 0)
    if n < 0:
        raise DDSException(n, f'Occurred when counting the matched endpoints of {entity!r}')
    return int(n)


def matched_handles(entity):
    """Instance handles of the endpoints matched by a writer or a reader, taken again while
    the binding raises IndexError (an endpoint matched during the call)."""
    get = (entity.get_matched_subscriptions if isinstance(entity, DataWriter)
           else entity.get_matched_publications)
    for _ in range(4):
        try:
            return get()
        except IndexError:
            continue
    return get()
