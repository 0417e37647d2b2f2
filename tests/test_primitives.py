"""Primitives judged by physics: nominal plans tie the knot at a high rate on any machine;
a missed grasp is a failure; the policy retries, goes back or gives up on what it sees.

A nominal episode is chaotic: one ulp of difference in numpy, BLAS or libm changes which
seeds tie the knot. So no test names a seed that must tie; the rates below are asserted
with a margin under the rate measured over 200 nominal episodes (docs/simulator.md), both
with numpy's own SIMD paths and with its baseline ones, as an older CPU would run it.
"""

from __future__ import annotations

import collections
import json
import os
import subprocess
from dataclasses import dataclass
from functools import cache

import numpy as np
import pytest
from knotlog_runner import run_knotlog, start_knotlog
from scipy.stats import binom

from knotlog.recorder.environment import Environment
from knotlog.recorder.memory import Memory
from knotlog.recorder.policy import choose_primitive, perceive
from knotlog.recorder.primitives import NAMES, REGISTRY, Variation
from knotlog.recorder.settings import EpisodeSettings
from knotlog.recorder.topology import Topology, analyse
from knotlog.recorder.trajectory import StepPlan
from knotlog.schemas.labels import LABEL_FAILURE

NOMINAL_EPISODES = 20  # the first episodes of base seed 0, at noise 0
# Measured over 200 nominal episodes (base seeds 0 and 1, docs/simulator.md#measured): the
# share that tie the knot, and per primitive the share of its attempts that succeed.
KNOT_RATE = 0.60
ATTEMPT_SUCCESS_RATE = {
    "straighten": 0.63,
    "make_loop": 0.93,
    "open_loop": 0.94,
    "tuck_under": 0.81,
    "pass_through": 0.75,
    "tighten": 0.87,
}
# A count fails its test only below this lower binomial quantile of the measured rate: a
# machine on which the rate holds fails a given check about once in a thousand suites.
FALSE_ALARM = 0.001
SIMD_PATHS = {"native": {}, "baseline": {"NPY_DISABLE_CPU_FEATURES": "X86_V3"}}


@dataclass(frozen=True)
class Run:
    steps: list[dict[str, object]]

    @property
    def episodes(self) -> dict[int, list[dict[str, object]]]:
        out: dict[int, list[dict[str, object]]] = collections.defaultdict(list)
        for step in self.steps:
            out[int(str(step["episode"]))].append(step)
        return out

    @property
    def knots(self) -> int:
        return sum(
            1
            for steps in self.episodes.values()
            if steps[-1]["overhand"] and steps[-1]["label"] == "tighten"
        )

    def attempt_success(self, name: str) -> tuple[int, int]:
        tried = [s for s in self.steps if s["attempted"] == name]
        return sum(s["label"] == name for s in tried), len(tried)


@cache
def nominal_runs() -> dict[str, Run]:
    """The first NOMINAL_EPISODES nominal episodes, run by `knotlog simulate` once with
    each of numpy's SIMD paths, in two processes at once."""
    command = ["simulate", "--episodes", str(NOMINAL_EPISODES), "--noise", "0"]
    command += ["--format", "jsonl", "--progress", "never"]
    if "NPY_DISABLE_CPU_FEATURES" in os.environ:  # the suite itself runs on baseline paths
        return {"this run's": _finish(_start(command, {}))}
    started = {name: _start(command, extra) for name, extra in SIMD_PATHS.items()}
    return {name: _finish(process) for name, process in started.items()}


def _start(command: list[str], extra: dict[str, str]) -> subprocess.Popen[str]:
    return start_knotlog(*command, env={**os.environ, **extra})


def _finish(process: subprocess.Popen[str]) -> Run:
    out, err = process.communicate(timeout=1200)
    assert process.returncode == 0, err
    return Run([json.loads(line) for line in out.splitlines()])


def fewest_expected(trials: int, rate: float) -> int:
    """The fewest successes of `trials` that a true `rate` gives in all but FALSE_ALARM of
    runs (the binomial's lower quantile)."""
    return int(binom.ppf(FALSE_ALARM, trials, rate))


def test_the_knot_check_catches_the_old_policys_rate_more_often_than_not() -> None:
    # The old policy tied one nominal episode in five on some machines: it would fail the
    # check below in most suites, while today's fails it once in a thousand.
    fewest = fewest_expected(NOMINAL_EPISODES, KNOT_RATE)
    assert binom.cdf(fewest - 1, NOMINAL_EPISODES, 0.2) > 0.5
    assert binom.cdf(fewest - 1, NOMINAL_EPISODES, KNOT_RATE) <= FALSE_ALARM


@pytest.mark.parametrize("paths", list(SIMD_PATHS))
def test_nominal_episodes_tie_the_knot_at_a_high_rate_with_either_simd_path(paths: str) -> None:
    runs = nominal_runs()
    run = runs.get(paths) or next(iter(runs.values()))
    assert len(run.episodes) == NOMINAL_EPISODES
    assert run.knots >= fewest_expected(NOMINAL_EPISODES, KNOT_RATE), [
        [(s["attempted"], s["reason"]) for s in steps] for steps in run.episodes.values()
    ]


@pytest.mark.parametrize("name", NAMES)
def test_every_primitive_mostly_succeeds_on_a_clean_scene_at_noise_zero(name: str) -> None:
    for paths, run in nominal_runs().items():
        ok, tried = run.attempt_success(name)
        assert tried >= 1, f"{paths}: {name} never attempted"
        fewest = fewest_expected(tried, ATTEMPT_SUCCESS_RATE[name])
        assert ok >= fewest, f"{paths}: {name} {ok} of {tried}, expected at least {fewest}"


def test_a_grasp_aimed_five_centimetres_beside_the_rope_is_a_missed_grasp() -> None:
    straighten = REGISTRY["straighten"]
    with Environment(0, EpisodeSettings()) as env:
        world = env.world
        n = world.rope_params.n_links
        x = (np.arange(n) - (n - 1) / 2) * world.rope_params.link_length_m
        world.place_rope(np.stack([x, np.zeros(n), np.full(n, 0.005)], axis=1))
        world.settle()
        scene, memory = perceive(env.look().points_in_world, Memory())
        env.follow_standing_end(scene.rope.ends_in_world[0])
        beside = Variation((0.0, 0.05), (0.0, 0.0), 1.0, 1.0, 0.0)  # rope lies along x
        before = env.rope_state()
        plan = straighten.plan(scene, memory, beside, np.random.default_rng(0))
        trace = env.execute(StepPlan("straighten", plan.trajectories))
        outcome = straighten.judge(before, env.rope_state(), plan, trace)
    assert (outcome.success, outcome.reason) == (False, "missed_grasp")


def test_the_same_seed_prints_identical_jsonl_twice() -> None:
    command = ("simulate", "--episodes", "1", "--seed", "7", "--format", "jsonl")
    runs = [run_knotlog(*command, "--progress", "never") for _ in "ab"]
    assert [r.returncode for r in runs] == [0, 0]
    assert runs[0].stdout == runs[1].stdout
    assert runs[0].stdout.count("\n") >= 1


def _curls(n: int) -> Topology:
    """Topology of a flat curve with `n` curls in a row: n crossings."""
    t = np.linspace(-0.75 * np.pi, (2 * n - 2 + 0.75) * np.pi, 400) if n else np.arange(5.0)
    xy = np.column_stack([0.6 * t - np.sin(t), -np.cos(t)]) if n else np.column_stack([t, t])
    topology = analyse(np.column_stack([xy, np.linspace(0.0, 1.0, len(xy))]))
    assert topology.n_crossings == n
    return topology


def test_the_episode_policy_goes_on_retries_goes_back_or_gives_up_on_what_it_sees() -> None:
    index = {name: i for i, name in enumerate(NAMES)}
    tuck, passing, tighten = index["tuck_under"], index["pass_through"], index["tighten"]
    assert choose_primitive(tuck, False, _curls(3)) == tuck  # after a success: go on
    assert choose_primitive(tuck, True, _curls(1)) == tuck  # retry from its start state
    assert choose_primitive(passing, True, _curls(1)) == tuck  # back to the latest that fits
    assert choose_primitive(passing, True, _curls(0)) == 0  # start over
    # Crossings no primitive starts from: laid out again while no knot can be tied yet, ...
    assert choose_primitive(tuck, True, _curls(3)) == 0
    assert choose_primitive(passing, True, _curls(4)) == 0
    assert choose_primitive(tighten, True, _curls(4)) is None  # ... else the robot gives up
    # ... and once: a straighten that left crossings is not tried again on them.
    assert choose_primitive(0, True, _curls(2)) is None
    assert choose_primitive(0, True, _curls(0), readable=False) is None
    assert choose_primitive(0, True, _curls(0)) == 0  # no crossing: only off target, retry
    # A rope the camera cannot read is acted on only by a planner that needs no skeleton:
    # straighten (by the footprint's tips) while no knot is tied, tighten after.
    assert choose_primitive(passing, True, _curls(0), readable=False) == 0
    assert choose_primitive(tighten, True, _curls(0), readable=False) == tighten


@pytest.mark.slow
@pytest.mark.xfail(reason="issue 15: pass_through and tighten are 3-6 % of default steps")
def test_the_default_dataset_has_a_quarter_to_two_fifths_failures_and_every_primitive() -> None:
    from knotlog.recorder.episode import iter_episodes

    labels: collections.Counter[str] = collections.Counter()
    for _, steps in iter_episodes(0, EpisodeSettings(), steps=300, episodes=None):
        labels.update(r.result.label for r in steps)
    total = sum(labels.values())
    assert 0.25 <= labels[LABEL_FAILURE] / total <= 0.40, labels
    for name in NAMES:
        assert labels[name] / total >= 0.08, labels
