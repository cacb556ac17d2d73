"""A read whose answer DDS dropped is asked again (qg_stack.processes.call_service).

Fast DDS drops a service response when the client's response reader is not matched 100 ms
after the request (rmw_fastrtps #467); the client then waits for ever. Here a server that
never answers the first request stands for the lost answer, over real DDS on a domain of its
own: a read asked again gets its answer, a call that must not be sent twice does not.
"""

from __future__ import annotations

import threading

import pytest

pytest.importorskip('rclpy')

import rclpy  # noqa: E402
from rcl_interfaces.srv import GetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402

from qg_stack.processes import call_service, fresh_domain_id  # noqa: E402


class _Lost(Exception):
    """The first request: no answer is sent."""


@pytest.fixture
def server_and_client():
    domain = fresh_domain_id()
    contexts = [rclpy.context.Context(), rclpy.context.Context()]
    for context in contexts:
        rclpy.init(context=context, domain_id=domain)
    server = rclpy.create_node('lossy_server', context=contexts[0])
    client = rclpy.create_node('reader', context=contexts[1])
    requests = []

    def answer(request, response):
        requests.append(list(request.names))
        if len(requests) == 1:
            raise _Lost()
        return response
    server.create_service(GetParameters, 'lossy/get_parameters', answer)
    server_executor = SingleThreadedExecutor(context=contexts[0])
    server_executor.add_node(server)
    running = True

    def serve():
        while running:
            try:
                server_executor.spin_once(timeout_sec=0.05)
            except _Lost:
                pass
    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    client_executor = SingleThreadedExecutor(context=contexts[1])
    client_executor.add_node(client)
    try:
        yield client, client_executor, requests
    finally:
        running = False
        thread.join(5.0)
        for executor, node, context in ((server_executor, server, contexts[0]),
                                        (client_executor, client, contexts[1])):
            executor.shutdown()
            node.destroy_node()
            rclpy.shutdown(context=context)


def test_a_read_is_asked_again_and_answered_when_its_first_answer_is_lost(server_and_client):
    client, executor, requests = server_and_client
    response = call_service(client, executor, GetParameters, '/lossy/get_parameters',
                            GetParameters.Request(names=['mode']), timeout_s=20.0,
                            resend_after_s=0.5)
    assert response is not None and requests == [['mode'], ['mode']]


def test_without_resend_a_lost_answer_is_no_answer(server_and_client):
    client, executor, requests = server_and_client
    assert call_service(client, executor, GetParameters, '/lossy/get_parameters',
                        GetParameters.Request(names=['mode']), timeout_s=2.0) is None
    assert requests == [['mode']]
