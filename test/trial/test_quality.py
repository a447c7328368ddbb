"""Per-trial data quality: a spoiled trial is marked and counted, the block goes on."""

from hvroc_ros.trial.events import Trial
from hvroc_ros.trial.quality import (
    RunQuality,
    TrialDeadlines,
    TrialFault,
    assess,
    reason_category,
)

DT_NS = 10_000_000


def trial(index: int, analysed: bool, samples: int = 5) -> Trial:
    step = index * (samples + 1)
    return Trial(index, -0.12, 0.12, 'human', step, step * DT_NS, samples, 0.01, analysed)


def states_of(trials: list[Trial], drop: set[int] = frozenset()) -> dict[int, tuple]:
    stamps = {t.due_ns + k * DT_NS for t in trials for k in range(t.samples)}
    return {stamp: (0.0, 0.0, 0.0) for stamp in stamps - drop}


def test_marks_and_missing_states_make_a_degraded_run():
    trials = [trial(i, analysed=i % 2 == 0) for i in range(6)]
    events = [
        {'phase': 'invalid', 'trial': 2, 'node': 'mass_damper_sim',
         'reason': 'stale human force: from t = 3'},
        {'phase': 'invalid', 'trial': 2, 'node': 'sim_human', 'reason': 'first state not seen'},
        {'phase': 'finished', 'planned': 5, 'planned_analysed': 3, 'top_up': 1,
         'min_valid_analysed': 2},
    ]
    lost = trials[3].due_ns + 2 * DT_NS  # one state of trial 3 never reached the bag
    quality = assess(trials, events, states_of(trials, {lost}), lost_states=1)
    assert quality.status == 'degraded' and quality.enough
    assert quality.invalid == [
        TrialFault(2, 'mass_damper_sim', 'stale human force: from t = 3'),  # its first reason
        TrialFault(3, 'recorder', 'states missing from the bag: 1 of 5'),
    ]
    assert (quality.planned, quality.announced, quality.recorded) == (5, 6, 5)
    assert (quality.valid, quality.valid_analysed, quality.top_up) == (4, 2, 1)
    assert quality.phrase() == (
        '2/3 valid analysed reaches (2 invalid: 1 stale human force, '
        '1 states missing from the bag), 1 top-up trial'
    )
    record = quality.as_record()
    assert record['quality'] == 'degraded' and record['lost_states'] == 1
    assert record['invalid'][1] == {'trial': 3, 'node': 'recorder',
                                    'reason': 'states missing from the bag: 1 of 5'}


def test_a_clean_run_is_ok_and_too_few_valid_reaches_are_not_enough():
    trials = [trial(i, analysed=True) for i in range(3)]
    finished = {'phase': 'finished', 'planned': 3, 'planned_analysed': 3, 'top_up': 0,
                'min_valid_analysed': 3}
    clean = assess(trials, [finished], states_of(trials))
    assert clean.status == 'ok' and clean.enough and clean.invalid == []
    assert clean.phrase() == '3/3 valid analysed reaches'
    spoiled = assess(trials, [{'phase': 'invalid', 'trial': 0, 'node': 'n', 'reason': 'x: y'},
                              finished], states_of(trials))
    assert not spoiled.enough and spoiled.valid_analysed == 2


def test_reason_category_is_the_text_before_the_colon():
    assert reason_category('deadline misses: 3 of 100 ticks late') == 'deadline misses'
    assert reason_category('announcement refused') == 'announcement refused'
    assert RunQuality(1, 1, 1, 1, 1, 1).reasons() == {}


def test_deadlines_spoil_a_trial_over_its_budget_gap_or_catch_up():
    one = trial(0, True, samples=100)
    budget = TrialDeadlines(DT_NS, budget=0.02, gap_max_ns=50_000_000)
    late = [budget.tick(one, k * DT_NS + DT_NS, k * DT_NS) for k in range(3)]
    assert late[:2] == [None, None]  # 2 of 100 late: within the budget
    assert late[2] == 'deadline misses: 3 of 100 ticks late (budget 2%)'
    gap = TrialDeadlines(DT_NS, budget=0.5, gap_max_ns=50_000_000)
    assert gap.tick(one, 0, 0) is None
    assert gap.tick(one, 60_000_000, 60_000_000).startswith('deadline misses: a gap of 60 ms')
    catch_up = TrialDeadlines(DT_NS, budget=0.5, gap_max_ns=50_000_000)
    assert catch_up.tick(None, 0, 0) is None  # between trials nothing is spoiled
    assert catch_up.tick(one, 40_000_000, -30_000_000).startswith(
        'deadline misses: a tick 70 ms late')
