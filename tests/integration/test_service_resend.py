"""Every service call of the stack survives a lost answer (qg_stack.processes.call_service).

Fast DDS drops a service response when the client's response reader is not matched 100 ms
after the request (rmw_fastrtps #467); the client then waits for ever. Here a server whose
first answer is lost (served, then not sent) stands for it, over real DDS on a domain of its
own, for each service the stack calls: get_parameters and set_parameters_atomically (served
twice alike), start_episode (qg_common.episodes.EpisodeEndpoint) and split_bag (the recorder
node): the request is sent again and answered, and a request that acts is not acted on twice
(its request_id's repeat gets the first answer: qg_common.repeats).
"""

from __future__ import annotations

import threading
from types import SimpleNamespace

import pytest
import rclpy
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import GetParameters, SetParametersAtomically
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from qg_common.episodes import EpisodeEndpoint
from qg_common.repeats import new_request_id
from qg_msgs.srv import StartEpisode
from qg_recording.node import RecorderNode
from qg_stack.episodes import split_bag
from qg_stack.processes import call_service, fresh_domain_id, release_domain_id, set_node_parameters

pytestmark = pytest.mark.integration

RESEND_S = 0.5


class _Lost(Exception):
    """The first request: served, but its answer is never sent."""


class LosesFirstAnswer:
    """A node whose services serve every request and lose the first answer of each."""

    def create_service(self, srv_type, name, callback, **kwargs):
        requests = self.__dict__.setdefault('requests', [])

        def lossy(request, response):
            requests.append(request)
            answered = callback(request, response)
            if len(requests) == 1:
                raise _Lost()
            return answered
        return super().create_service(srv_type, name, lossy, **kwargs)


class LossyNode(LosesFirstAnswer, Node):
    pass


class LossyRecorder(LosesFirstAnswer, RecorderNode):
    pass


@pytest.fixture
def dds():
    """(server context, start(server node) -> None, client node, its executor) on a domain of
    the test's own; the server spun in a thread."""
    domain = fresh_domain_id()
    contexts = [rclpy.context.Context(), rclpy.context.Context()]
    for context in contexts:
        rclpy.init(context=context, domain_id=domain)
    client = rclpy.create_node('caller', context=contexts[1])
    client_executor = SingleThreadedExecutor(context=contexts[1])
    client_executor.add_node(client)
    server_executor = SingleThreadedExecutor(context=contexts[0])
    servers, running, threads = [], [True], []

    def serve():
        while running[0]:
            try:
                server_executor.spin_once(timeout_sec=0.05)
            except _Lost:
                pass

    def start(node) -> None:
        servers.append(node)
        server_executor.add_node(node)
        threads.append(threading.Thread(target=serve, daemon=True))
        threads[-1].start()
    try:
        yield contexts[0], start, client, client_executor
    finally:
        running[0] = False
        for thread in threads:
            thread.join(5.0)
        for node in servers:
            if hasattr(node, 'close'):
                node.close()
            node.destroy_node()
        server_executor.shutdown()
        client_executor.shutdown()
        client.destroy_node()
        for context in contexts:
            rclpy.shutdown(context=context)
        release_domain_id(domain)


@pytest.fixture
def lossy_reader(dds):
    """(the server of /lossy/get_parameters, client node, its executor)."""
    context, start, client, executor = dds
    server = LossyNode('lossy', context=context, start_parameter_services=False)
    server.create_service(GetParameters, 'lossy/get_parameters',
                          lambda request, response: response)
    start(server)
    return server, client, executor


def test_a_read_is_asked_again_and_answered_when_its_first_answer_is_lost(lossy_reader):
    server, client, executor = lossy_reader
    response = call_service(client, executor, GetParameters, '/lossy/get_parameters',
                            GetParameters.Request(names=['mode']), timeout_s=20.0,
                            resend_after_s=RESEND_S)
    assert response is not None and [list(r.names) for r in server.requests] == [['mode']] * 2


def test_without_resend_a_lost_answer_is_no_answer(lossy_reader):
    server, client, executor = lossy_reader
    assert call_service(client, executor, GetParameters, '/lossy/get_parameters',
                        GetParameters.Request(names=['mode']), timeout_s=2.0,
                        resend_after_s=None) is None
    assert len(server.requests) == 1


def test_parameters_set_atomically_are_set_when_the_first_answer_is_lost(dds):
    # Sent again after processes.RESEND_S (2 s), as run_stack's calls are.
    context, start, client, executor = dds
    server = LossyNode('controller', context=context, start_parameter_services=False)
    server.declare_parameter('mode', 'none')
    sets = []

    def on_set(params):
        sets.append([(p.name, p.value) for p in params])
        return SetParametersResult(successful=True)
    server.add_on_set_parameters_callback(on_set)

    def set_atomically(request, response):
        from rclpy.parameter import Parameter
        response.result = server.set_parameters_atomically(
            [Parameter.from_parameter_msg(p) for p in request.parameters])
        return response
    server.create_service(SetParametersAtomically, '/controller/set_parameters_atomically',
                          set_atomically)
    start(server)
    assert set_node_parameters(client, executor, {'mode': 'proposed'}, '/controller',
                               timeout_s=20.0) is None
    # Served twice, the same values: what one set gives.
    assert len(server.requests) == 2 and sets == [[('mode', 'proposed')]] * 2
    assert server.get_parameter('mode').value == 'proposed'


def test_an_episode_asked_again_starts_once_and_its_caller_is_answered(dds):
    context, start, client, executor = dds
    server = LossyNode('plant', context=context)
    started = []
    endpoint = EpisodeEndpoint(server, lambda request: started.append(request.episode))
    start(server)
    request = StartEpisode.Request(episode=3, name='none', steps=10,
                                   request_id=new_request_id())
    response = call_service(client, executor, StartEpisode, '/plant/start_episode', request,
                            timeout_s=20.0, resend_after_s=RESEND_S)
    assert response is not None and response.success, response
    assert len(server.requests) == 2 and started == [3]
    assert endpoint.running and endpoint.current.episode == 3
    # Another request (a new id) for the running episode is refused: the repeat was known
    # by its id, not let through.
    again = StartEpisode.Request(episode=4, name='none', steps=10, request_id=new_request_id())
    refused = call_service(client, executor, StartEpisode, '/plant/start_episode', again,
                           timeout_s=20.0)
    assert refused is not None and not refused.success and started == [3]


def test_a_split_asked_again_splits_once_and_its_caller_gets_the_report(dds, tmp_path):
    context, start, client, executor = dds
    first, second = tmp_path / 'bag_1', tmp_path / 'bag_2'
    recorder = LossyRecorder(context=context, cli_args=[
        '--ros-args', '-p', f'output:={first}', '-p', "topics:=['/clock']"])
    start(recorder)
    monitor = SimpleNamespace(node=client, executor=executor)
    # A second split into bag_2 would be refused (the folder exists by then): GraphError.
    report = split_bag(monitor, second, service='/recorder/split_bag')
    assert len(recorder.requests) == 2
    assert recorder.requests[0].request_id == recorder.requests[1].request_id != 0
    assert any('/clock' in line for line in report), report
    assert (first / 'metadata.yaml').is_file() and recorder.session.bag.path == second
