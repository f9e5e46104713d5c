"""The running trial owns its schedule (engine.live): typed cut and clamp events of the setup,
applied when they fall due; live changes recorded the same way; one builder of trace marks."""

import numpy as np
import pytest

from engine.genome import random_population
from engine.genome_file import Genome
from engine.live import (
    BnClamp,
    LevelCut,
    ScheduledTrial,
    TrialSetup,
    TrialSetupError,
    event_from_dict,
    levels_unavailable,
    schedule_from_dicts,
    sense_at,
)
from engine.maze import maze_arrays
from engine.trial import Lesion, LiveTrial


@pytest.fixture(scope="module")
def genome():
    bits = random_population("bottleneck", 1, np.random.default_rng(3))[0]
    return Genome("bottleneck", bits)


def _by_hand(params, cond, **options):
    """The reference: LiveTrial with the same cuts and clamps set by hand at steps 4 and 7."""
    t = LiveTrial(params, cond, session=3, **options)
    t.advance(4)
    t.set_lesion(Lesion(cut_lower=True))
    t.advance(3)
    t.set_clamp((1.5, -2.0))
    t.run()
    return t.result()


def test_a_scheduled_trial_equals_the_same_cuts_made_by_hand(genome):
    p, c = genome.params, genome.conditions
    setup = TrialSetup(tuple(p.tn0[2]), 3, sensor_noise=True, motor_noise=True, seed=9,
                       schedule=(BnClamp(7, (1.5, -2.0)), LevelCut(4, cut_lower=True)))
    trial = ScheduledTrial(p, c, setup)
    trial.advance_to(10_000)
    got = trial.result()
    ref = _by_hand(p, c, sensor_noise=True, motor_noise=True, seed=9)
    assert (got.outcome, got.steps, got.sequence) == (ref.outcome, ref.steps, ref.sequence)
    np.testing.assert_array_equal(got.trace.gamma, ref.trace.gamma)
    np.testing.assert_array_equal(got.trace.pose, ref.trace.pose)
    # the schedule is sorted by step; what it did is in the trial's own record
    assert [e.step for e in setup.schedule] == [4, 7]
    view = trial.view()
    assert view.done and view.lesion == Lesion(cut_lower=True) and view.bn_clamp == (1.5, -2.0)
    assert [(ch.event.step, ch.scheduled, ch.action) for ch in view.changes] == \
        [(4, True, "cut lower"), (7, True, "clamp")]


def test_live_changes_equal_scheduled_ones_and_make_the_replay_schedule(genome):
    p, c = genome.params, genome.conditions
    setup = TrialSetup(tuple(p.tn0[2]), 3, sensor_noise=True, motor_noise=True, seed=9)
    trial = ScheduledTrial(p, c, setup)
    trial.advance_to(4)
    assert trial.change_levels(cut_lower=True)
    assert not trial.change_levels(cut_lower=True)  # no change: nothing recorded
    trial.advance_to(7)
    assert trial.change_clamp((1.5, -2.0))
    trial.advance_to(10_000)
    ref = _by_hand(p, c, sensor_noise=True, motor_noise=True, seed=9)
    np.testing.assert_array_equal(trial.result().trace.gamma, ref.trace.gamma)
    sched = [e.to_dict() for e in trial.replay_schedule()]
    assert sched == [{"step": 4, "kind": "lesion", "cut_upper": False, "cut_lower": True},
                     {"step": 7, "kind": "clamp", "bn": [1.5, -2.0]}]
    # that schedule, as a setup, is the same trial again
    again = ScheduledTrial(p, c, TrialSetup(setup.tn0, 3, sensor_noise=True, motor_noise=True,
                                            seed=9, schedule=schedule_from_dicts(sched)))
    again.advance_to(10_000)
    np.testing.assert_array_equal(again.result().trace.pose, trial.result().trace.pose)
    assert not trial.change_levels(cut_upper=True)  # the trial is over: nothing changes


def test_marks_are_the_engines_events_and_the_changes_with_what_they_did(genome):
    p, c = genome.params, genome.conditions
    setup = TrialSetup(tuple(p.tn0[0]), 1, schedule=(LevelCut(2, cut_upper=True),))
    trial = ScheduledTrial(p, c, setup)
    trial.advance_to(5)
    trial.change_levels(cut_upper=False, cut_lower=True)
    trial.change_clamp((0.5, 0.5))
    trial.advance_to(6)
    trial.change_clamp(None)
    trial.advance_to(10_000)
    marks = trial.marks()
    changes = [m for m in marks if m["kind"] in ("lesion", "clamp")]
    assert [(m["step"], m["action"], m.get("scheduled", False)) for m in changes] == \
        [(2, "cut upper", True), (5, "uncut upper, cut lower", False), (5, "clamp", False),
         (6, "unclamp", False)]
    engine_events = [m for m in marks if m["kind"] not in ("lesion", "clamp")]
    assert engine_events == trial.result().trace.events
    assert [m["step"] for m in marks] == sorted(m["step"] for m in marks)
    assert trial.marks(upto=5) == [m for m in marks if m in changes[:3] or
                                   (m in engine_events and m["step"] < 5)]


def test_setups_and_events_refuse_what_is_out_of_range():
    for kwargs, words in (({"tn0": (10.5, 0)}, "TN initial states: the first value"),
                          ({"tn0": (0, 1), "bn_clamp": (0, 10.01)}, "BN clamp"),
                          ({"tn0": (0, 1), "session": 13}, "session must be an integer 1-12"),
                          ({"tn0": (0, 1), "seed": -1}, "seed must be"),
                          ({"tn0": (0, 1), "seed": 2 ** 63}, "seed must be"),
                          ({"tn0": (float("nan"), 1)}, "outside")):
        with pytest.raises(TrialSetupError, match=words):
            TrialSetup(**kwargs)
    for d, words in (({"step": -1, "kind": "lesion"}, "step must be an integer 0-1999"),
                     ({"step": 3, "kind": "teleport"}, "kind must be"),
                     ({"step": 3, "kind": "clamp", "bn": [0, 0], "x": 1}, "unknown field"),
                     ({"step": 3, "kind": "lesion", "cut_upper": 1}, "true or false"),
                     ({"step": True, "kind": "lesion"}, "step must be"),
                     ([1, 2], "an object")):
        with pytest.raises(TrialSetupError, match=words):
            event_from_dict(d, "schedule[0]")
    assert event_from_dict({"step": 3, "kind": "clamp", "bn": None}) == BnClamp(3, None)


def test_a_setup_says_what_needs_levels_and_a_full_network_refuses_it():
    full = Genome("full", random_population("full", 1, np.random.default_rng(4))[0])
    assert "no levels" in levels_unavailable(full.params.topology)
    setup = TrialSetup((0.0, 0.0), schedule=(BnClamp(3, (1.0, 1.0)), LevelCut(5)))
    assert setup.level_uses() == ["clamping the BNs"]
    assert TrialSetup((0.0, 0.0), cut_lower=True).level_uses() == ["cutting a level"]
    assert TrialSetup((0.0, 0.0), schedule=(LevelCut(5),)).level_uses() == []
    with pytest.raises(ValueError, match="no levels"):
        ScheduledTrial(full.params, full.conditions, TrialSetup((0.0, 0.0), cut_upper=True))


def test_sense_at_a_pose_is_what_the_robot_read_there(genome):
    p, c = genome.params, genome.conditions
    t = LiveTrial(p, c, session=1)
    t.advance(60)
    rec = t.record()
    home = maze_arrays(c).home
    for k in range(60):
        np.testing.assert_array_equal(sense_at(c, rec.pose[k - 1] if k else home), rec.inputs[k])


# --- three-level: cuts of either bottleneck, clamps of either pair -----------------------------

@pytest.fixture(scope="module")
def three():
    from engine.conditions import Conditions

    bits = random_population("three-level", 1, np.random.default_rng(2))[0]
    return Genome("three-level", bits, Conditions(depth=4))


def test_a_scheduled_cut_of_the_second_bottleneck_equals_the_same_cut_made_live(three):
    p, c = three.params, three.conditions
    base = dict(tn0=tuple(p.tn0[0]), session=1, sensor_noise=True, motor_noise=True, seed=5)
    live = ScheduledTrial(p, c, TrialSetup(**base))
    live.advance_to(30)
    assert live.change_levels(cut_bottlenecks=[[1, "below"]])
    assert not live.change_levels(cut_bottlenecks=((1, "below"),))  # the same cut: no change
    live.advance_to(45)
    assert live.change_clamp((2.0, -3.0), 1)
    live.advance_to(10_000)
    sched = [e.to_dict() for e in live.replay_schedule()]
    assert sched == [{"step": 30, "kind": "lesion", "cut_upper": False, "cut_lower": False,
                      "cut_bottlenecks": [[1, "below"]]},
                     {"step": 45, "kind": "clamp", "bn": [2.0, -3.0], "bottleneck": 1}]
    marks = [m for m in live.marks() if m["kind"] in ("lesion", "clamp")]
    assert [m["action"] for m in marks] == ["cut BN3-BN4 from below", "clamp BN3-BN4"]
    again = ScheduledTrial(p, c, TrialSetup(**base, schedule=schedule_from_dicts(sched)))
    again.advance_to(10_000)
    a, b = live.result(), again.result()
    np.testing.assert_array_equal(a.trace.gamma, b.trace.gamma)
    np.testing.assert_array_equal(a.trace.pose, b.trace.pose)
    intact = ScheduledTrial(p, c, TrialSetup(**base))
    intact.advance_to(10_000)
    g0 = intact.result().trace.gamma
    k = min(len(g0), len(a.trace.gamma))
    assert k > 30 and np.array_equal(g0[:30], a.trace.gamma[:30])  # the same until the cut
    assert not np.array_equal(g0[:k], a.trace.gamma[:k])
    v = live.view()
    assert v.lesion.cut_bottlenecks == ((1, "below"),) and v.clamp_bottleneck == 1


def test_cuts_are_kept_in_the_networks_one_form(three):
    p, c = three.params, three.conditions
    t = ScheduledTrial(p, c, TrialSetup((0.0, 0.0), cut_bottlenecks=[[0, "below"]]))
    assert t.lesion == Lesion(cut_lower=True)
    t.advance_to(3)
    assert not t.change_levels(cut_lower=True)  # the same cut said the other way
    assert t.change_levels(cut_bottlenecks=[[1, "above"], [0, "above"]])
    ch = t.view().changes[-1]
    assert ch.event.to_dict() == {"step": 3, "kind": "lesion", "cut_upper": True,
                                  "cut_lower": True, "cut_bottlenecks": [[0, "above"]]}
    assert ch.action == "cut upper, cut BN1-BN2 from above"


def test_bottleneck_cuts_and_clamps_refuse_what_is_out_of_range(genome, three):
    for value, words in (([[2, "below"]], "bottleneck must be an integer 0-1"),
                         ([[0, "sideways"]], "side must be 'below' or 'above'"),
                         ([[True, "below"]], "integer 0-1"),
                         ([0, "below"], "must be a pair"),
                         ("below", "must be a list")):
        with pytest.raises(TrialSetupError, match=words):
            TrialSetup((0.0, 0.0), cut_bottlenecks=value)
        with pytest.raises(TrialSetupError, match=words):
            event_from_dict({"step": 1, "kind": "lesion", "cut_bottlenecks": value})
    with pytest.raises(TrialSetupError, match="clamp_bottleneck must be"):
        TrialSetup((0.0, 0.0), bn_clamp=(1.0, 1.0), clamp_bottleneck=3)
    with pytest.raises(TrialSetupError, match="bottleneck must be"):
        event_from_dict({"step": 1, "kind": "clamp", "bn": [1, 1], "bottleneck": "1"})
    assert TrialSetup((0.0, 0.0), clamp_bottleneck=1).clamp_bottleneck == 0  # nothing held
    # the bottleneck network has one bottleneck: refused before the first step, whenever due
    p, c = genome.params, genome.conditions
    for setup in (TrialSetup((0.0, 0.0), cut_bottlenecks=[[1, "below"]]),
                  TrialSetup((0.0, 0.0),
                             schedule=(LevelCut(50, cut_bottlenecks=((1, "above"),)),)),
                  TrialSetup((0.0, 0.0), schedule=(BnClamp(50, (1.0, 1.0), 1),))):
        with pytest.raises(ValueError, match="one bottleneck"):
            ScheduledTrial(p, c, setup)
    # the JSON of a setup builds it again (a repeat in the worker)
    s = TrialSetup((1.0, 2.0), bn_clamp=(0.5, 0.5), clamp_bottleneck=1,
                   cut_bottlenecks=[[1, "below"], [0, "above"]])
    assert TrialSetup(**s.to_dict()) == s
    assert s.to_dict()["cut_bottlenecks"] == [[0, "above"], [1, "below"]]
