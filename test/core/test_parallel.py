"""A forked call and the caller that waits for it: shared work gives the bits of work done alone.

The identification's last step runs ahead in a forked process; once the caller has nothing left
to do, it solves half of each finite-difference batch and half of the score covariance. The
result must not depend on whether, or when, that help came.
"""

import multiprocessing
import time
from dataclasses import replace

import numpy as np
import pytest

from hvroc_ros.core._parallel import ForkedCall, Parent
from hvroc_ros.core.isoc import (
    _Model,
    _TrajectoryLikelihood,
    parameters_to_vector,
    trial_moments,
)
from test.core.reference import PAPER_SUBJECT
from test.core.test_isoc import _trials

SUBJECT = replace(PAPER_SUBJECT, horizon=40)  # short, so that each batch takes milliseconds


def _likelihood(n_trials: int) -> tuple[_TrajectoryLikelihood, np.ndarray]:
    _, trials = _trials(SUBJECT, n_trials, seed=2)
    likelihood = _TrajectoryLikelihood(_Model(SUBJECT, ('p', 'v', 'f')), trial_moments(trials))
    theta = parameters_to_vector(SUBJECT) + 0.05
    # A first batch nearby, so that the batches below start warm, as in the search.
    likelihood.derivatives(theta - 0.01)
    return likelihood, theta


def _wait_for_the_caller(parent: Parent) -> None:
    """In the forked call: wait until the caller waits in result() and takes requests."""
    deadline = time.monotonic() + 30.0
    while not parent.helping():
        if time.monotonic() > deadline:
            raise TimeoutError('the caller never came to wait for the result')
        time.sleep(0.01)


def _once_helped(parent: Parent, likelihood: _TrajectoryLikelihood, theta: np.ndarray) -> tuple:
    """In the forked copy: wait for the caller's help, then take derivatives and scores."""
    _wait_for_the_caller(parent)
    likelihood.model.partner = parent
    value, gradient, information = likelihood.derivatives(theta)
    return (value, gradient, information, likelihood.score_covariance(theta),
            likelihood.model.evaluations, likelihood.model.warm_state)


def test_a_batch_and_the_scores_shared_with_the_waiting_caller_give_the_bits_of_one_process():
    likelihood, theta = _likelihood(n_trials=41)  # odd: the halves of the trials differ in size
    served = []

    def serve(request, exchange):
        served.append(request[0])
        return likelihood.take_share(request, exchange)

    with ForkedCall(_once_helped, likelihood, theta, serve=serve) as call:
        shared = call.result()
    assert served == ['trajectory', 'scores']
    # The caller's serving changed nothing of its own copy: it now does all the work alone.
    evaluations = likelihood.model.evaluations
    value, gradient, information = likelihood.derivatives(theta)
    alone = (value, gradient, information, likelihood.score_covariance(theta),
             likelihood.model.evaluations)
    assert likelihood.model.evaluations - evaluations == 13
    assert shared[0] == alone[0]
    for shared_array, alone_array in zip(shared[1:4], alone[1:4], strict=True):
        np.testing.assert_array_equal(shared_array, alone_array)
    assert shared[4] == alone[4]
    # The next batch's warm start is made from all 13 rows, whichever process solved them.
    (shared_anchor, shared_tangent), (anchor, tangent) = shared[5], likelihood.model.warm_state
    for shared_array, alone_array in zip((*shared_anchor, *shared_tangent),
                                         (*anchor, *tangent), strict=True):
        np.testing.assert_array_equal(shared_array, alone_array)


def _fails_after_asking(parent: Parent) -> None:
    _wait_for_the_caller(parent)
    parent.request('work')
    raise ValueError('the forked call failed in the middle of shared work')


def test_an_error_of_the_forked_call_reaches_the_caller_serving_it():
    # The caller waits in the exchange of a request the call will never finish: it must raise
    # the call's error, not wait for ever.
    def serve(request, exchange):
        return exchange(request)

    with ForkedCall(_fails_after_asking, serve=serve) as call:
        with pytest.raises(ValueError, match='failed in the middle of shared work'):
            call.result()


def _tells_and_returns(parent: Parent, value: int) -> int:
    for step in range(3):
        parent.tell(step)
    return value * 2


def test_a_call_without_serve_reports_its_messages_and_result():
    told = []
    with ForkedCall(_tells_and_returns, 21) as call:
        assert call.result(told.append) == 42
    assert told == [0, 1, 2]


def _returns_at_once(parent: Parent) -> str:
    return 'done'


def test_a_call_that_ended_before_its_caller_waits_still_gives_its_result():
    # The caller offers its help to a process that is gone: that must not break the pipe.
    with ForkedCall(_returns_at_once, serve=lambda request, exchange: None) as call:
        deadline = time.monotonic() + 30.0
        while multiprocessing.active_children() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert call.result() == 'done'


def _tells_then_waits_for_its_caller(parent: Parent) -> str:
    parent.tell('started')
    _wait_for_the_caller(parent)
    return 'done'


def test_poll_takes_the_messages_so_far_and_does_not_wait_for_the_result():
    # The synthesis polls its forked share's progress between its own steps: a poll that waited
    # for the result would run the two shares one after the other. This call ends only once the
    # caller waits in result(), so a poll that waited would fail on the call's timeout.
    told = []
    with ForkedCall(_tells_then_waits_for_its_caller,
                    serve=lambda request, exchange: None) as call:
        while not told:
            assert not call.poll(told.append)
            time.sleep(0.01)
        assert told == ['started']
        assert call.result() == 'done'
