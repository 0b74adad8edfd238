"""The arming step (:func:`tail_rig_bridge.arming.arm_rig`) on stand-ins for the node, client and executor.

Time is an explicit clock that the stand-in executor advances by what it was asked to wait.
"""

from types import SimpleNamespace

from tail_rig_bridge import arming


class _Future:
    def __init__(self, answer=None):
        self.answer = answer

    def done(self):
        return self.answer is not None

    def result(self):
        return self.answer


class _Rig:
    """Node, client and executor in one: answers are handed out in order; None = an answer that never comes."""

    def __init__(self, answers):
        self.answers = list(answers)
        self.now = 0.0
        self.requests = 0
        self.removed = []

    # node
    def create_client(self, kind, name):
        return self

    def destroy_client(self, client):
        pass

    # client
    def service_is_ready(self):
        return True

    def call_async(self, request):
        assert request.data is True
        self.requests += 1
        return _Future(self.answers.pop(0) if self.answers else None)

    def remove_pending_request(self, future):
        self.removed.append(future)

    # executor
    def spin_until_future_complete(self, future, timeout_sec):
        if not future.done():
            self.now += timeout_sec

    def spin_once(self, timeout_sec):
        self.now += timeout_sec

    def clock(self):
        return self.now


def _answer(success, message):
    return SimpleNamespace(success=success, message=message)


def test_a_lost_answer_is_asked_again_and_the_rig_arms():
    # The answer to the first request (refused: no target yet) is lost; the second request is answered "armed".
    rig = _Rig([None, _answer(True, "armed")])
    lines = []
    assert arming.arm_rig(rig, rig, 60.0, log=lines.append, clock=rig.clock)
    assert rig.requests == 2 and len(rig.removed) == 1
    assert lines == [f"/rig/arm: no answer within {arming.ANSWER_WAIT_S:g} s; asking again", "/rig/arm: armed (armed)"]
    assert rig.now < 2 * arming.ANSWER_WAIT_S + 1.0  # (not the whole timeout: before, it waited 60 s for the lost one)


def test_refusals_are_retried_until_the_timeout_then_it_says_so():
    rig = _Rig([_answer(False, "no target connected")] * 1000)
    lines = []
    assert not arming.arm_rig(rig, rig, 5.0, log=lines.append, clock=rig.clock)
    assert lines[-1] == "the bridge did not arm within 5 s" and rig.requests >= 5.0 / (arming.RETRY_S + 0.1) - 1
