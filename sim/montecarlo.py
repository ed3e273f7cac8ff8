"""Monte Carlo: N runs of one scenario on dask.distributed, committed run by run, resumable.

Run k is the scenario with seed s_k = :func:`run_seed` (master seed, k): every sensor
error, the radar noise and the a-priori state are drawn anew from it (their own streams,
``sim.sensors.seeds``, ``sim.estimation.prior_seed``), so ``bet run SCENARIO --set
seed=s_k`` reproduces run k alone. With ``montecarlo.disperse`` the entry state and/or the
atmosphere (its two temperature offsets and a wind offset, truth.atmosphere) are drawn too (stream 4 of s_k) and JSBSim flies per run
(``bet montecarlo … --run K`` reproduces it); otherwise the truth is flown once and
shared with the workers.

Engine: a dask ``LocalCluster`` of K worker processes, or an existing scheduler, fed a
bounded window of tasks (three per worker thread) refilled as runs finish. The parent is
the only writer: each finished run goes to its own file ``<output>.runs/run-<k>.h5``
(atomic rename) before the next is reported, so a kill at any moment loses nothing that
had finished; the same command resumes. The run is also appended to the result being
built and folded into the running statistics (:mod:`sim.montecarlo_store`,
:mod:`sim.running_statistics`): the parent holds no run, and the last step only adds the
statistics and renames the file into place. What a run stores (``RUN_FIELDS``, chunked
gzip+shuffle): the BET's and the filter's errors and formal σ per axis on the 1 Hz epochs
and their 9-state NEES (float32, :data:`RUN_DTYPE`; the times float64), the run summary
(drawn error terms included, for a reviewer; its ``--run K`` reproduces the run) — not the
120 Hz truth. A sweep (:mod:`sim.sweep`, few runs) keeps its runs in memory
(:class:`RunStore`) and writes its file at the end.

Statistics (Bar-Shalom, Li & Kirubarajan, *Estimation with Applications to Tracking and
Navigation*, §5.4): σ-ratio per state group = Monte Carlo rms error / rms formal σ (1 for
a consistent filter); the average NEES over N runs per epoch against the two-sided 95 %
band χ²(9N)/N; the mean, median and 95th percentile of every ``bet`` / ``filter`` key.
The same per arc (``arcs``, ``filter_arcs``: tracked and untracked, each run's arc from
its own accepted radar rows; :func:`arc_statistics` says how they are pooled).
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from pathlib import Path

import numpy as np
import yaml
from scipy.stats import chi2

from estimator.errors import InputError
from sim.run_store import FORMAT, RUN_DTYPE, RUN_FIELDS, RunStore, read_record  # noqa: F401  (the engine's API)
from sim.running_statistics import AERO_KEYS, nees_mean_test, own_epochs

GROUPS = {"pos": slice(0, 3), "vel": slice(3, 6), "att": slice(6, 9)}


# ------------------------------------------------------------------------- one run

def run_seed(master_seed: int, k: int) -> int:
    """The scenario seed of run k: 63 bits of ``SeedSequence(master, spawn_key=(k,))``."""
    word = np.random.SeedSequence(master_seed, spawn_key=(k,)).generate_state(2, np.uint32)
    return int((int(word[0]) << 31) ^ int(word[1]))


def run_scenario(scenario, k: int):
    """Scenario of run k: its seed, and the dispersed truth fields when asked for."""
    seed = run_seed(scenario.seed, k)
    mc = scenario.montecarlo
    data = scenario.model_dump(mode="json")
    data["seed"] = seed
    if mc.disperse:
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(4,)))
        z = rng.standard_normal(10)          # always drawn: a term's σ never shifts another's draw
        ei = data["truth"]["entry_interface"]
        if "entry_state" in mc.disperse:
            ei["altitude_m"] += mc.entry_altitude_m * z[0]
            ei["speed_mps"] += mc.entry_speed_mps * z[1]
            ei["flight_path_deg"] += mc.entry_flight_path_deg * z[2]
            ei["heading_deg"] += mc.entry_heading_deg * z[3]
            ei["latitude_deg"] += mc.entry_latitude_deg * z[4]
            ei["longitude_deg"] += mc.entry_longitude_deg * z[5]
        if "atmosphere" in mc.disperse:
            atm = data["truth"]["atmosphere"]
            atm["delta_t_k"] += mc.atmosphere_delta_t_k * z[6]
            atm["graded_delta_t_k"] += mc.atmosphere_graded_delta_t_k * z[7]
            atm["wind"] = [[h, n + mc.atmosphere_wind_mps * z[8], e + mc.atmosphere_wind_mps * z[9]]
                           for h, n, e in atm["wind"]]
    return type(scenario).model_validate(data)


def simulate_run(scenario_yaml: str, k: int, truth=None, key: str | None = None,
                 as_is: bool = False) -> dict:
    """Run k of the scenario (a worker task): what the statistics need, as plain arrays.
    ``as_is``: run the scenario with its own seed (a sweep point of one run)."""
    from sim.runner import execute
    from sim.scenario import Scenario
    from sim.score import estimate_errors
    scenario = Scenario.model_validate(yaml.safe_load(scenario_yaml))
    if not as_is:
        scenario = run_scenario(scenario, k)
    result = execute(scenario, truth)
    est = result.estimate
    if est is None:
        raise InputError("no tracking measurement in this run (no station sees the vehicle above its "
                         "elevation mask after sensors.tracking.start_s, or there is no station), "
                         "so there is no estimate to score")
    on_grid = np.abs(est.t - np.round(est.t)) < 1e-6          # the common 1 Hz epochs
    t = est.t[on_grid]
    span = est.residuals.accepted_span()
    record = {"key": key if key is not None else str(k), "k": k, "seed": scenario.seed, "t": t,
              "tracked_s": np.asarray(span if span is not None else (np.nan, np.nan), float)}
    for name, history in (("bet", est.smoothed), ("filter", est.filtered)):
        err = estimate_errors(history, est.t, result.truth)
        e = np.concatenate([err["pos"], err["vel"], err["att"]], axis=1)[on_grid]
        P = history.P[on_grid]
        record[f"{name}_error"] = e.astype(RUN_DTYPE)
        record[f"{name}_sigma"] = np.sqrt(np.einsum("eii->ei", P)).astype(RUN_DTYPE)
        record[f"{name}_nees"] = np.einsum("ei,ei->e", e, np.linalg.solve(P, e[..., None])[..., 0]).astype(RUN_DTYPE)
    summary = dict(result.summary)
    timing = summary.pop("timing")
    record["summary_json"] = json.dumps(summary, sort_keys=True)
    record["timing_json"] = json.dumps(timing, sort_keys=True)
    return record


# ------------------------------------------------------------------------- statistics

def _percentiles(values: list[float]) -> dict:
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], float)
    if len(a) == 0:
        return {"mean": None, "p50": None, "p95": None}
    return {"mean": float(a.mean()), "p50": float(np.percentile(a, 50)), "p95": float(np.percentile(a, 95))}




def aero_statistics(summaries: list[dict]) -> dict | None:
    """The Monte Carlo's ``aero`` block: mean/p50/p95 of each run's statistics and the
    σ-ratio of C_D and ρ, √(mean over runs of rms relative error²) / √(mean of rms relative σ²)
    (every run has the same epochs, so this is the ratio pooled over all samples). None
    when a run has no aero block (sim.aero_score makes the blocks)."""
    blocks = [s.get("aero") for s in summaries]
    if not blocks or not all(b and b.get("samples") for b in blocks):
        return None
    out = {"atmosphere": blocks[0]["atmosphere"], "qbar_min_pa": blocks[0]["qbar_min_pa"]}
    out |= {k: _percentiles([b[k] for b in blocks]) for k in AERO_KEYS}
    out["sigma_ratio"] = {n: float(np.sqrt(np.mean([b[f"{n}_rel_rms"] ** 2 for b in blocks])
                                           / np.mean([b[f"{n}_sigma_rel_rms"] ** 2 for b in blocks])))
                          for n in ("cd", "rho")}
    return out


def statistics(records: list[dict]) -> dict:
    """Across runs: σ-ratios, average NEES against its 95 % band, key distributions."""
    n = len(records)
    t0 = max(r["t"][0] for r in records)
    t1 = min(r["t"][-1] for r in records)
    grid = np.arange(math.ceil(t0 - 1e-6), math.floor(t1 + 1e-6) + 1.0)

    def on_grid(r, name):          # float64 arithmetic whatever the stored precision
        idx = np.searchsorted(r["t"], grid)
        return np.asarray(r[name][idx], float)

    spans = [r.get("tracked_s", (np.nan, np.nan)) for r in records]      # NaN: no tracked arc
    tracked = np.stack([(grid >= a) & (grid <= b) for a, b in spans])
    summaries = [json.loads(r["summary_json"]) for r in records]
    out_json: dict = {"runs": n, "converged_runs": sum(s.get("converged") is True for s in summaries),
                      "iterations": _percentiles([s.get("iterations") for s in summaries])}
    arrays: dict = {"t": (grid, "s", "common 1 Hz grid")}
    lo, hi = chi2.ppf([0.025, 0.975], 9 * n) / n
    for name in ("bet", "filter"):
        err = np.stack([on_grid(r, f"{name}_error") for r in records])      # (N, E, 9)
        sig = np.stack([on_grid(r, f"{name}_sigma") for r in records])
        nees = np.stack([on_grid(r, f"{name}_nees") for r in records]).mean(axis=0)
        ratio = {}
        for group, sl in GROUPS.items():
            e2 = np.sum(err[..., sl] ** 2, axis=-1)              # (N, E)
            s2 = np.sum(sig[..., sl] ** 2, axis=-1)
            ratio[group] = float(np.sqrt(e2.mean() / s2.mean()))
            arrays[f"{name}_rms_error_{group}"] = (np.sqrt(e2.mean(axis=0)), "m, m/s or rad",
                                                   "Monte Carlo rms of the 3-axis error per epoch")
            arrays[f"{name}_rms_sigma_{group}"] = (np.sqrt(s2.mean(axis=0)), "m, m/s or rad",
                                                   "rms over runs of the RSS formal 1σ per epoch")
        arrays[f"{name}_nees_mean"] = (nees, "1", "average 9-state NEES over the runs per epoch")
        inside = float(np.mean((nees >= lo) & (nees <= hi)))
        key = "" if name == "bet" else "filter_"
        out_json[f"{key}sigma_ratio"] = ratio
        out_json[f"{key}nees_in_band_fraction"] = inside
        all_nees = np.stack([on_grid(r, f"{name}_nees") for r in records])
        own = [_own_arc_nees(r, name) for r in records]
        out_json["arcs" if name == "bet" else "filter_arcs"] = {
            arc: arc_statistics(err, sig, all_nees, mask, run_sums=np.array([o[j] for o in own]))
            for j, (arc, mask) in enumerate((("tracked", tracked), ("untracked", ~tracked)))}
        keys = [k for k, v in summaries[0][name].items() if isinstance(v, (int, float)) or v is None]
        out_json[name] = {k: _percentiles([s[name].get(k) for s in summaries]) for k in keys}
    aero = aero_statistics(summaries)
    if aero is not None:
        out_json["aero"] = aero
    out_json["nees_band"] = [float(lo), float(hi)]
    out_json["epochs"] = int(len(grid))
    return {"json": out_json, "arrays": arrays}


def _own_arc_nees(record: dict, name: str) -> np.ndarray:
    """(2, 2): [tracked, untracked] × [Σ NEES, epochs] over the run's own integer epochs
    (as :class:`sim.running_statistics.RunningStatistics` folds a run, before the common grid
    is known)."""
    _, idx, tracked = own_epochs(record)
    nees = np.asarray(record[f"{name}_nees"], float)[idx]
    return np.array([[nees[m].sum(), m.sum()] for m in (tracked, ~tracked)], float)


def arc_statistics(err: np.ndarray, sig: np.ndarray, nees: np.ndarray, mask: np.ndarray,
                   run_sums: np.ndarray | None = None) -> dict:
    """σ-ratio per group and NEES of one arc, each run's arc its own (``mask`` (N, E): the
    epoch lies in that run's arc; the tracked arc = first to last accepted radar sample).

    Pooling: σ-ratio = √(Σ e² / Σ σ²) over every (run, epoch) pair of the arc; NEES per
    epoch = mean over the n_e runs whose arc holds the epoch, against that epoch's own
    two-sided 95 % band χ²(9·n_e)/n_e; ``nees_in_band_fraction`` over the epochs with
    n_e ≥ 1; ``nees_mean`` over all pairs (9 for a consistent filter), ``nees_mean_se`` and
    ``nees_mean_z`` its test with the runs as the samples (:func:`nees_mean_test`; ``run_sums``
    (N, 2) each run's arc Σ NEES and epoch count, default from ``mask``)."""
    err, sig, nees = (np.asarray(a, float) for a in (err, sig, nees))     # float32 runs: float64 sums
    count = mask.sum(axis=0)                                   # runs per epoch
    if not mask.any():
        return {"sigma_ratio": {g: None for g in GROUPS}, "nees_in_band_fraction": None,
                "nees_mean": None, "nees_mean_se": None, "nees_mean_z": None, "epochs": 0, "run_epochs": 0}
    ratio = {}
    for group, sl in GROUPS.items():
        e2 = np.sum(err[..., sl] ** 2, axis=-1)[mask]
        s2 = np.sum(sig[..., sl] ** 2, axis=-1)[mask]
        ratio[group] = float(np.sqrt(e2.sum() / s2.sum()))
    used = count > 0
    mean = np.where(mask, nees, 0.0).sum(axis=0)[used] / count[used]
    lo = chi2.ppf(0.025, 9 * count[used]) / count[used]
    hi = chi2.ppf(0.975, 9 * count[used]) / count[used]
    return {"sigma_ratio": ratio, "nees_in_band_fraction": float(np.mean((mean >= lo) & (mean <= hi))),
            "nees_mean": float(nees[mask].mean()),
            **(nees_mean_test(np.where(mask, nees, 0.0).sum(axis=1), mask.sum(axis=1)) if run_sums is None
               else nees_mean_test(run_sums[:, 0], run_sums[:, 1])),
            "epochs": int(used.sum()), "run_epochs": int(mask.sum())}


# ------------------------------------------------------------------------- the engine

def run_tasks(tasks: list[dict], store: RunStore, *, workers, scheduler, progress: bool,
              clock: dict, base=None) -> None:
    """Run the tasks not yet in ``store`` on dask; commit each as it finishes.

    A task: ``{"key", "yaml", "k", "as_is", "share"}``; ``share`` = the task's truth is the
    truth of ``base`` (flown once, as a dask task the runs depend on), else each task flies."""
    from dask.distributed import as_completed
    from tqdm import tqdm

    from estimator import h5store
    from sim.cluster import connect, task_failure
    todo = [t for t in tasks if t["key"] not in store.done]
    clock["resumed_runs"] = len(tasks) - len(todo)
    if not todo:
        return
    client, cluster = connect(workers, scheduler)
    try:
        truth = None
        if any(t["share"] for t in todo):
            # the shared truth is a task, not scattered data: if the worker holding it dies
            # (the only worker of a cluster, say), dask flies it again on another one
            from sim.truth import fly
            truth = client.submit(fly, base, key=f"bet-truth-{hashlib.sha1(base.to_yaml().encode()).hexdigest()[:16]}")
        # every worker imports the run's modules while one flies the shared truth (else the
        # others wait for the truth idle, then each pays the imports at its first run)
        warm = [client.submit(_warm_up, workers=[address], allow_other_workers=False, pure=False,
                              key=f"bet-warm-up-{i}-{address}")
                for i, address in enumerate(client.scheduler_info().get("workers", {}))]
        def submit(t):
            return client.submit(simulate_run, t["yaml"], t["k"], truth if t["share"] else None,
                                 t["key"], t["as_is"],
                                 key=f"bet-{hashlib.sha1((t['yaml'] + t['key']).encode()).hexdigest()[:16]}")
        # A bounded window of tasks in flight, refilled as runs finish: the scheduler, the
        # client and the workers hold O(workers) tasks and results, not O(N) (issue 20).
        queue = iter(todo)
        labels: dict = {}
        ahead = as_completed()
        window = _window(client)
        for t in queue:
            future = submit(t)
            labels[future.key] = t.get("label", f"run {t['k']}")
            ahead.add(future)
            if len(labels) >= window:
                break
        with tqdm(total=len(tasks), initial=len(tasks) - len(todo), desc="runs", unit="run",
                  disable=not progress, dynamic_ncols=True) as bar:
            while not ahead.is_empty():
                # poll (the main thread sleeps, where a signal lands cleanly; the command
                # line's handler also leaves h5store.interrupted set if its raise is swallowed)
                if h5store.interrupted:
                    raise KeyboardInterrupt
                batch = ahead.next_batch(block=False)
                if not batch:
                    time.sleep(0.1)
                    continue
                for future in batch:
                    label = labels.pop(future.key)
                    try:
                        record = future.result()
                    except Exception as exc:              # a run failed on its worker
                        raise task_failure(label, exc) from None
                    future.release()
                    store.commit(record)
                    bar.update(1)
                del future, batch, record
                window = _window(client)
                while len(labels) < window:
                    t = next(queue, None)
                    if t is None:
                        break
                    future = submit(t)
                    labels[future.key] = t.get("label", f"run {t['k']}")
                    ahead.add(future)
                    del future
        del warm
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _warm_up() -> None:
    """Import what a run uses (a worker task; ~2.3 s of CPU in a fresh process)."""
    import estimator.estimate  # noqa: F401
    import sim.runner  # noqa: F401
    import sim.score  # noqa: F401
    import sim.sensors  # noqa: F401


def _window(client) -> int:
    """Tasks kept in flight: three per worker thread (at least 4), so no worker waits for
    the parent to hand it the next run."""
    try:
        threads = sum(client.nthreads().values())
    except Exception:                   # a scheduler between workers: keep going
        threads = 1
    return max(4, 3 * threads)


def per_run_timing(records: list[dict]) -> dict:
    """Mean stage times of the runs (s)."""
    runs_timing = [json.loads(r["timing_json"]) for r in records]
    return {k: round(float(np.mean([t.get(k, 0.0) for t in runs_timing])), 3) for k in runs_timing[0]}


def montecarlo(scenario, n: int, output: Path, *, workers: int | None = None,
               scheduler: str | None = None, force: bool = False, progress: bool = True) -> dict:
    """N runs of ``scenario`` (module docstring); returns the statistics JSON (with timing)."""
    from sim.output_safety import OutputLock
    from sim.cluster import check_engine
    from sim.runfiles import check_run_count
    check_run_count(n, f"-n {n}")
    check_engine(workers, scheduler)
    with OutputLock(output):
        return _montecarlo(scenario, n, Path(output), workers, scheduler, force, progress)


def _montecarlo(scenario, n, output, workers, scheduler, force, progress) -> dict:
    from sim.runfiles import check_seeds, refuse_dropped_runs
    start = time.perf_counter()
    identity = scenario.to_yaml()
    from sim.montecarlo_store import AppendStore, write_statistics
    store = AppendStore(output, identity, force)
    keys = [str(k) for k in range(n)]
    check_seeds(store.done, lambda key: run_seed(scenario.seed, int(key)) if key.isdigit() else None,
                output)
    refuse_dropped_runs(store.done, keys, output, force)
    shared = not scenario.montecarlo.disperse
    tasks = [{"key": key, "yaml": identity, "k": k, "as_is": False, "share": shared,
              "label": f"run {k} (seed {run_seed(scenario.seed, k)}; --run {k} reproduces it)"}
             for k, key in enumerate(keys)]
    clock: dict = {}
    try:
        store.begin(scenario, keys)
        run_tasks(tasks, store, workers=workers, scheduler=scheduler, progress=progress, clock=clock,
                  base=scenario)
        result = {}
        finish = time.perf_counter()
        store.finish(lambda f, stats: (write_statistics(f, n, stats), result.update(stats["json"])))
        clock["finish_s"] = round(time.perf_counter() - finish, 3)      # flat in N (issue 20)
    finally:
        store.close()
    clock["wall_s"] = round(time.perf_counter() - start, 3)
    clock["per_run_s"] = store.stats.per_run_timing()
    result["timing"] = clock
    result["output"] = str(output)
    return result
