"""qg_common.repeats: a request repeated with its id gets the first answer, and nothing is done."""

from qg_common.repeats import RepeatedRequests, new_request_id
from qg_msgs.srv import SplitBag


def test_a_repeat_gets_the_first_answer_and_is_not_served_again():
    served = []

    def serve(request, response):
        served.append(request.output)
        response.success, response.message = True, f'recording into {request.output}'
        response.report = [f'closed for {request.output}']
        return response
    repeats = RepeatedRequests()
    request = SplitBag.Request(output='/tmp/a', request_id=new_request_id())
    first = repeats.answer(request, SplitBag.Response(), serve)
    again = repeats.answer(request, SplitBag.Response(), serve)
    assert served == ['/tmp/a']
    assert (again.success, again.message, list(again.report)) == (
        first.success, first.message, list(first.report))


def test_requests_without_an_id_or_with_a_new_one_are_each_served():
    served = []

    def serve(request, response):
        served.append(request.output)
        response.success = True
        return response
    repeats = RepeatedRequests()
    for request in (SplitBag.Request(output='/tmp/a'), SplitBag.Request(output='/tmp/a'),
                    SplitBag.Request(output='/tmp/b', request_id=new_request_id()),
                    SplitBag.Request(output='/tmp/c', request_id=new_request_id())):
        repeats.answer(request, SplitBag.Response(), serve)
    assert served == ['/tmp/a', '/tmp/a', '/tmp/b', '/tmp/c']


def test_request_ids_are_never_zero_and_differ():
    ids = {new_request_id() for _ in range(1000)}
    assert 0 not in ids and len(ids) == 1000
