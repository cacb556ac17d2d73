"""A service request sent again because its answer was lost is answered again, not run twice.

Fast DDS drops a service's answer when the client's response reader is not matched yet
(rmw_fastrtps #467) and the client then waits for ever, so every call of the stack sends its
request again after a while without an answer (``qg_stack.processes.call_service``). A read or
a parameter set may simply be served twice; a request that acts (start an episode, split the
bag) carries a ``request_id`` of the caller's (``new_request_id``), and the server keeps its
last answer (:class:`RepeatedRequests`): the same id again gets that answer, nothing is done.
"""

from __future__ import annotations

import random
from typing import Callable, Dict, TypeVar

__all__ = ['new_request_id', 'RepeatedRequests']

Response = TypeVar('Response')


def new_request_id() -> int:
    """A request id no other caller uses (64 random bits, never 0: 0 is no id)."""
    return random.getrandbits(64) or 1


class RepeatedRequests:
    """The last answered request id of one service and its answer's fields."""

    def __init__(self) -> None:
        self._last_id = 0
        self._fields: Dict[str, object] = {}

    def answer(self, request, response: Response,
               serve: Callable[[object, Response], Response]) -> Response:
        """``serve(request, response)``, or the last answer again when ``request`` repeats the
        last request (the same non-zero ``request_id``)."""
        request_id = int(getattr(request, 'request_id', 0))
        if request_id and request_id == self._last_id:
            for name, value in self._fields.items():
                setattr(response, name, value)
            return response
        answered = serve(request, response)
        self._last_id = request_id
        self._fields = {name: getattr(answered, name) for name in _field_names(answered)}
        return answered


def _field_names(message) -> list:
    """The fields of a ROS message (its generated class lists them)."""
    return list(message.get_fields_and_field_types())
