"""Shared fixtures: every expensive product made once per test run and reused by the tests
that only read it.

Session fixtures (ask for them by name; never change what they return — copy a file
before writing to it, `dataclasses.replace` an object instead of assigning into it):

* ``sts1_truth`` — ``(scenario, truth)`` of scenarios/sts1_nominal.yaml, flown in JSBSim.
* ``rcs_truth`` — the same for scenarios/sts1_rcs.yaml (jet-like roll control).
* ``sts1_files`` — ``(truth.h5, sensors.h5)``: that truth as ``bet truth`` writes it and
  its sensors as ``bet sense`` would (the scenario's seed).
* ``sts1_run`` — ``(path, RunResult)``: ``bet run`` of sts1_nominal on ``sts1_truth``
  (``sim.runner.run``).
* ``own_world_run`` — RunResult of sts1_nominal with the radar rows as the filter's own
  h(x) (``test_estimator.OWN_WORLD``, the world of DESIGN.md's covariance analysis).
* ``sts1_mc2`` — a finished 2-run Monte Carlo file of sts1_nominal (one local worker).

A new shared product: a session fixture whose body is ``return once(tmp_path_factory,
"name", make)``, ``make(folder)`` building it (files into ``folder``). Under pytest-xdist
(``-n 2``, README's test command) :func:`once` makes it on the first worker that asks,
under a file lock in the run's shared temporary folder, and the other workers read the
same product back (pickled), so each truth is flown once per test run, not once per worker.
A shared file's and a shared result's sha256 are checked when the session ends
(:func:`guarded`): a test that changed one errors there.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import pickle
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
STS1_NOMINAL = ROOT / "scenarios" / "sts1_nominal.yaml"
STS1_RCS = ROOT / "scenarios" / "sts1_rcs.yaml"


def once(tmp_path_factory, name: str, make):
    """``make(folder)`` evaluated once per test run, xdist workers included (see module doc)."""
    if os.environ.get("PYTEST_XDIST_WORKER") is None:
        return make(tmp_path_factory.mktemp(name))
    shared = tmp_path_factory.getbasetemp().parent / "shared"   # the run's folder, common to the workers
    shared.mkdir(exist_ok=True)
    done = shared / f"{name}.pickle"
    with open(shared / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if done.exists():
            return pickle.loads(done.read_bytes())
        folder = shared / name
        folder.mkdir(exist_ok=True)          # a worker that failed making it may have left it
        value = make(folder)
        partial = done.with_suffix(".partial")
        partial.write_bytes(pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL))
        partial.replace(done)
        return value


def digest(thing) -> str:
    """sha256 of a file (a Path) or of an object's pickle."""
    data = thing.read_bytes() if isinstance(thing, Path) else pickle.dumps(thing, protocol=pickle.HIGHEST_PROTOCOL)
    return hashlib.sha256(data).hexdigest()


def guarded(value, *things):
    """Yield ``value``, then check that none of ``things`` (shared files, shared objects)
    changed: a test that wrote to one (instead of to a copy) makes the session error here."""
    before = [digest(x) for x in things]
    yield value
    changed = [str(x)[:80] for x, d in zip(things, before) if digest(x) != d]
    assert not changed, f"a test changed the shared {changed}: copy before writing"


def _fly(path):
    from sim.scenario import load_scenario
    from sim.truth import fly
    scenario = load_scenario(path)
    return scenario, fly(scenario)


@pytest.fixture(scope="session")
def sts1_truth(tmp_path_factory):
    """``(scenario, truth)`` for scenarios/sts1_nominal.yaml, flown in JSBSim once per test run."""
    flown = once(tmp_path_factory, "sts1_truth", lambda _: _fly(STS1_NOMINAL))
    yield from guarded(flown, flown[1])


@pytest.fixture(scope="session")
def rcs_truth(tmp_path_factory):
    """``(scenario, truth)`` for scenarios/sts1_rcs.yaml (jet-like roll), flown once per test run."""
    flown = once(tmp_path_factory, "rcs_truth", lambda _: _fly(STS1_RCS))
    yield from guarded(flown, flown[1])


@pytest.fixture(scope="session")
def sts1_files(sts1_truth, tmp_path_factory):
    """``(truth.h5, sensors.h5)`` of sts1_nominal (copy them to change them)."""
    def make(d):
        from sim.results import results_file
        from sim.sensors import sense
        scenario, truth = sts1_truth
        with results_file(d / "truth.h5", scenario) as f:
            truth.to_h5(f)
        with results_file(d / "sensors.h5", scenario) as f:
            sense(scenario, truth).to_h5(f)
        return d / "truth.h5", d / "sensors.h5"
    files = once(tmp_path_factory, "sts1_files", make)
    yield from guarded(files, *files)


@pytest.fixture(scope="session")
def sts1_run(sts1_truth, tmp_path_factory):
    """``(path, RunResult)``: ``bet run`` of sts1_nominal on the session's truth."""
    def make(d):
        from sim.runner import run
        scenario, truth = sts1_truth
        result = run(scenario, d / "sts1_nominal.h5", truth=truth)
        return d / "sts1_nominal.h5", result
    path, result = once(tmp_path_factory, "sts1_run", make)
    yield from guarded((path, result), path, result)


@pytest.fixture(scope="session")
def own_world_run(sts1_truth, tmp_path_factory):
    """RunResult of sts1_nominal in the filter's own measurement world (test_estimator.OWN_WORLD);
    its file is ``summary["output"]``."""
    def make(d):
        from sim.runner import run
        from test_estimator import OWN_WORLD, variant
        scenario, truth = sts1_truth
        return run(variant(scenario, **OWN_WORLD), d / "own_world.h5", truth=truth)
    result = once(tmp_path_factory, "own_world_run", make)
    yield from guarded(result, Path(result.summary["output"]), result)


@pytest.fixture(scope="session")
def sts1_mc2(tmp_path_factory):
    """A finished 2-run Monte Carlo of sts1_nominal on one local worker."""
    def make(d):
        from sim.montecarlo import montecarlo
        from sim.scenario import load_scenario
        montecarlo(load_scenario(STS1_NOMINAL), 2, d / "mc.h5", workers=1, progress=False)
        return d / "mc.h5"
    path = once(tmp_path_factory, "sts1_mc2", make)
    yield from guarded(path, path)


LONGEST_FILES = ("test_montecarlo.py", "test_regression.py", "test_estimator.py", "test_report_page.py",
                 "test_reliability.py", "test_consistency_power.py", "test_flight_data.py", "test_sweep.py")
"""The test files that take longest (``pytest --durations=60``, 2026-12-25: 140 to 40 s of
work each), in that order."""


def pytest_collection_modifyitems(session, config, items):
    """The longest files first (longest-processing-time-first): under ``-n 2 --dist loadfile``
    the workers take files in this order, so the short ones fill the end and both workers
    finish together instead of one idling while the other runs a long file it got last.
    The order within a file, and among the other files, is kept."""
    rank = {name: i for i, name in enumerate(LONGEST_FILES)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
