"""Monte-Carlo robustness study: S2 flown by N perturbed vehicles per controller.

Per run (seeded, the same draws for every controller, so comparisons are paired):
- mass × U(0.8, 1.2) and the three principal inertias × one common U(0.8, 1.2) (independent factors per
  axis could break the triangle inequality of the nominal Ixx = Iyy < Izz body: no rigid body has those);
- every disturbed channel's amplitude × U(0.5, 1.5) and phase U(0, 2π).
The controllers keep the nominal model. Each controller's batch runs vectorised (numpy over the runs)
and the controllers run in parallel on the machine's cores; with `--scheduler` the runs go in chunks to a
Dask cluster (flightstack.experiment.cluster).

Run i is the same in any chunk: its draws are the i-th of the study's draws (one stream for the study, drawn
whole: a few floats a run) and its sensor noise comes from its own seed, SeedSequence([seed, 7]).spawn(runs)[i].
So a study's runs.json is bit for bit the same locally and on a cluster of any size, whatever the chunking.
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from flightcore.control.controllers.presets import GAIN_SETS
from flightmath.airframe import Airframe
from flightstack.experiment.batch import (
    ERROR_CHANNELS,
    INPUT_CHANNELS,
    SIGMA_CHANNELS,
    BatchTruth,
    simulate_batch,
)
from flightstack.experiment.evaluation import CUTOFF_HZ, TRANSIENT_S
from flightstack.experiment.metrics import channel_metrics, input_metrics, sigma_metrics
from flightstack.experiment.scenarios import scenario
from sitl.model.config import plant_config
from sitl.model.disturbances import DisturbanceProfile

BASE_SCENARIO = "s2"
MASS_RANGE = (0.8, 1.2)
INERTIA_RANGE = (0.8, 1.2)
AMPLITUDE_RANGE = (0.5, 1.5)


@dataclass
class MonteCarloOutcome:
    metrics: dict
    table: str
    out_dir: Path


def draw(seed: int, runs: int, base: DisturbanceProfile):
    """The per-run draws: airframe factors and a disturbance profile with array amplitudes/phases."""
    rng = np.random.default_rng([seed, 2024])
    truth = BatchTruth(rng.uniform(*MASS_RANGE, runs), rng.uniform(*INERTIA_RANGE, runs))
    channels = {}
    draws = {"mass_factor": truth.mass_factor.tolist(), "inertia_factor": truth.inertia_factor.tolist()}
    for name, prof in base.active().items():
        amp = prof.amplitude * rng.uniform(*AMPLITUDE_RANGE, runs)
        phase = rng.uniform(0.0, 2.0 * np.pi, runs)
        channels[name] = replace(prof, amplitude=amp, phase_rad=phase)
        draws[f"{name}_amplitude"] = amp.tolist()
        draws[f"{name}_phase_rad"] = phase.tolist()
    return truth, DisturbanceProfile(channels), draws


def noise_seeds(seed: int, start: int, stop: int) -> list[np.random.SeedSequence]:
    """Runs start…stop-1's own noise seeds: the children SeedSequence([seed, 7]).spawn(runs) would give them."""
    return [np.random.SeedSequence([seed, 7], spawn_key=(i,)) for i in range(start, stop)]


def draw_chunk(seed: int, runs: int, base: DisturbanceProfile, start: int, stop: int):
    """Runs start…stop-1's part of the study's draws: (BatchTruth, DisturbanceProfile)."""
    truth, profile, _ = draw(seed, runs, base)
    part = BatchTruth(truth.mass_factor[start:stop], truth.inertia_factor[start:stop])
    channels = {name: replace(prof, amplitude=prof.amplitude[start:stop], phase_rad=prof.phase_rad[start:stop])
                for name, prof in profile.channels.items()}
    return part, DisturbanceProfile(channels)


def _run_one(job) -> dict:
    controller, config, seed, runs, duration = job
    return run_chunk(controller, config, seed, runs, duration, 0, runs)


def run_chunk(controller: str, config: str, seed: int, runs: int, duration: float, start: int, stop: int) -> dict:
    """Runs start…stop-1 of a study of `runs` runs, for one controller → their records, in order."""
    sc = scenario(BASE_SCENARIO)
    truth, profile = draw_chunk(seed, runs, sc.disturbance(seed), start, stop)
    res = simulate_batch(controller, GAIN_SETS[config], Airframe(), truth, sc.reference, sc.initial_state, profile,
                         plant_config(config), duration, seed=seed, noise_seeds=noise_seeds(seed, start, stop))
    per_run = []
    for i in range(stop - start):
        end = res.diverged_at[i] if res.diverged_at[i] >= 0 else len(res.t)
        t = res.t[:end]
        entry = {"diverged": bool(res.diverged_at[i] >= 0), "sim_s": float(end * 1e-3)}
        if end < 2:
            per_run.append(entry)
            continue
        entry["channels"] = {ch: channel_metrics(t, res.errors[:end, j, i].astype(float))
                             for j, ch in enumerate(ERROR_CHANNELS)}
        transient = min(TRANSIENT_S, 0.5 * t[-1])
        entry["inputs"] = {ch: input_metrics(t, res.inputs[:end, j, i].astype(float), transient, CUTOFF_HZ)
                           for j, ch in enumerate(INPUT_CHANNELS)}
        if res.sigma is not None:
            entry["sigma"] = {ch: sigma_metrics(t, res.sigma[:end, j, i].astype(float), None)
                              for j, ch in enumerate(SIGMA_CHANNELS)}
        per_run.append(entry)
    return {"controller": controller, "start": start, "wall_s": res.wall_s,
            "vehicle_steps": (stop - start) * len(res.t), "runs": per_run}


def _stats(values: list) -> dict | None:
    v = np.array([x for x in values if x is not None], dtype=float)
    if v.size == 0:
        return None
    q = np.percentile(v, [5, 25, 50, 75, 95])
    return {"n": int(v.size), "mean": float(v.mean()), "min": float(v.min()), "p5": float(q[0]), "p25": float(q[1]),
            "median": float(q[2]), "p75": float(q[3]), "p95": float(q[4]), "max": float(v.max())}


def summarise(runs: list[dict]) -> dict:
    """Distribution of every metric over the runs that did not diverge."""
    ok = [r for r in runs if not r["diverged"] and "channels" in r]
    out: dict = {}
    for group in ("channels", "inputs", "sigma"):
        if not ok or group not in ok[0]:
            out[group] = None
            continue
        out[group] = {}
        for ch in ok[0][group]:
            keys = ok[0][group][ch].keys()
            out[group][ch] = {k: _stats([r[group][ch][k] for r in ok]) for k in keys}
    return out


def study_metrics(config: str, seed: int, runs: int, duration: float) -> dict:
    return {
        "scenario": "montecarlo", "base_scenario": BASE_SCENARIO, "config": config, "seed": seed, "runs": runs,
        "duration_s": duration,
        "draws": {"mass_factor_range": MASS_RANGE, "inertia_factor_range": INERTIA_RANGE,
                  "amplitude_factor_range": AMPLITUDE_RANGE, "phase_range_rad": [0.0, 2 * np.pi]},
        "controllers": {},
    }


def study_draws(seed: int, runs: int) -> dict:
    return draw(seed, runs, scenario(BASE_SCENARIO).disturbance(seed))[2]


def run_montecarlo(config: str, controllers, duration_s, seed: int, runs: int, out_root: Path,
                   show_progress=None) -> MonteCarloOutcome:
    from flightstack.experiment.mcstore import StudyStore

    sc = scenario(BASE_SCENARIO)
    controllers = controllers or sc.controllers
    duration = duration_s if duration_s is not None else sc.duration_s
    jobs = [(c, config, seed, runs, duration) for c in controllers]
    workers = min(len(jobs), os.cpu_count() or 1)
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            done = list(pool.map(_run_one, jobs))
    else:
        done = [_run_one(j) for j in jobs]
    metrics = study_metrics(config, seed, runs, duration)
    store = StudyStore(out_root, controllers, runs)
    try:
        for d in done:
            store.add(d)
        metrics["controllers"] = store.controller_metrics(_stats)
        out_dir = store.commit(metrics, study_draws(seed, runs))
    except BaseException:
        store.abort()
        raise
    return MonteCarloOutcome(metrics, table(metrics), out_dir)


def table(metrics: dict) -> str:
    head = (f"{'controller':11s} {'diverged':>8s} {'rmse x p50 [p5,p95]':>24s} {'rmse y p50 [p5,p95]':>24s} "
            f"{'rmse z p50 [p5,p95]':>24s} {'TV T p50':>9s} {'steps/s':>9s}")
    lines = [f"montecarlo on {metrics['base_scenario']} [{metrics['config']}], {metrics['runs']} runs, "
             f"seed {metrics['seed']}", head, "-" * len(head)]
    for name, m in metrics["controllers"].items():
        d = m["distribution"]
        cells = []
        for ch in ("x", "y", "z"):
            st = d["channels"][ch]["rmse"] if d["channels"] else None
            cells.append("—" if st is None else f"{st['median']:.3f} [{st['p5']:.3f},{st['p95']:.3f}]")
        tv = d["inputs"]["thrust"]["tv_per_s"] if d["inputs"] else None
        lines.append(f"{name:11s} {m['diverged']:>4d}/{metrics['runs']:<3d} {cells[0]:>24s} {cells[1]:>24s} "
                     f"{cells[2]:>24s} {'—' if tv is None else format(tv['median'], '.0f'):>9s} "
                     f"{m['vehicle_steps_per_s'] or 0:9.0f}")
    return "\n".join(lines)
