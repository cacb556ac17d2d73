"""qg_common.episodes: a StartEpisode request as the node gets it (friction_substeps)."""

from types import SimpleNamespace

import pytest

from qg_common.episodes import EpisodeEndpoint, friction_substeps_field
from qg_msgs.srv import StartEpisode


class FakeNode:
    """What an EpisodeEndpoint uses of a node, the service's callback kept."""

    def __init__(self) -> None:
        self.callback = None
        self.lines = []

    def create_publisher(self, *args):
        return SimpleNamespace(publish=lambda msg: None)

    def create_service(self, srv_type, name, callback):
        self.callback = callback

    def get_logger(self):
        return SimpleNamespace(info=self.lines.append, error=self.lines.append)


def test_the_request_s_constants_and_its_default():
    request = StartEpisode.Request
    assert [friction_substeps_field(on) for on in (None, True, False)] == [
        request.FRICTION_SUBSTEPS_DEFAULT, request.FRICTION_SUBSTEPS_ON,
        request.FRICTION_SUBSTEPS_OFF]
    # ros2 service call without the field: the plant's parameter chooses.
    assert request().friction_substeps == request.FRICTION_SUBSTEPS_DEFAULT


@pytest.mark.parametrize('on', [None, True, False])
def test_the_node_gets_what_the_request_asks(on):
    node, started = FakeNode(), []
    EpisodeEndpoint(node, lambda request: started.append(request))
    response = node.callback(StartEpisode.Request(episode=3, steps=10,
                                                  friction_substeps=friction_substeps_field(on)),
                             StartEpisode.Response())
    assert response.success
    assert [(r.episode, r.steps, r.friction_substeps) for r in started] == [(3, 10, on)]


def test_an_unknown_friction_substeps_is_refused_in_one_line():
    node, started = FakeNode(), []
    EpisodeEndpoint(node, lambda request: started.append(request))
    response = node.callback(StartEpisode.Request(episode=1, friction_substeps=7),
                             StartEpisode.Response())
    assert not response.success and not started
    assert response.message == ("friction_substeps 7 is none of 0 (the plant's parameter), "
                                "1 (on), 2 (off)")
