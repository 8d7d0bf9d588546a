"""`flightstack experiment …` and `flightstack results …`: argument checking and the runs."""

from __future__ import annotations

import math
import sys
from pathlib import Path

from flightcore.control.controllers import CONTROLLER_NAMES
from flightstack.experiment.scenarios import SCENARIO_NAMES
from sitl.model.config import CONFIG_NAMES

EXPERIMENTS = (*SCENARIO_NAMES, "montecarlo", "all")
MAX_DURATION_S = 3600.0


class UsageError(ValueError):
    pass


def add_parsers(sub) -> None:
    p = sub.add_parser("experiment", help="reproduce the paper's scenarios in one process, as fast as possible",
                       description="Run the paper's §IV scenarios (and a Monte-Carlo study) in one process.")
    p.add_argument("experiment", metavar="EXPERIMENT", help=f"one of: {', '.join(EXPERIMENTS)}")
    p.add_argument("--config", default="paper", help="paper (wrench applied directly, the paper's gains) or "
                   "realistic (mixer, rotor limits and lag, sensor noise)")
    p.add_argument("--controllers", help=f"comma-separated, from: {', '.join(CONTROLLER_NAMES)}; a leading + "
                   "adds them to the scenario's own set (default: the scenario's set; `all` adds px4pid)")
    p.add_argument("--duration", type=float, help="seconds of simulated flight (default: the scenario's)")
    p.add_argument("--seed", type=int, default=0, help="seed of noise, gusts and Monte-Carlo draws")
    p.add_argument("--runs", type=int, default=100, help="Monte-Carlo runs per controller")
    p.add_argument("--out", type=Path, default=None, help="output directory (default: results/<config>)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run the Monte-Carlo runs on the Dask cluster of this "
                   "scheduler (e.g. tcp://HOST:8786; needs the `cluster` extra); the results are the same")
    p.add_argument("--chunk-runs", type=int, default=None, help="Monte-Carlo runs per cluster task "
                   "(default 100)")
    p.add_argument("--connect-timeout", type=float, default=10.0, help="seconds to wait for the scheduler")
    p.set_defaults(handler=run_experiment)

    r = sub.add_parser("results", help="write RESULTS.md from experiment output directories",
                       description="Evaluate the paper's claims against measured metrics and write RESULTS.md.")
    r.add_argument("dirs", nargs="+", type=Path, help="experiment output directories (one per config)")
    r.add_argument("-o", "--output", type=Path, default=Path("RESULTS.md"))
    r.set_defaults(handler=write_results)


def parse_controllers(text: str | None) -> tuple[bool, tuple[str, ...]] | None:
    """`a,b` replaces a scenario's controllers; `+a,b` adds to them. → (add, names) or None."""
    if text is None:
        return None
    add = text.startswith("+")
    names = tuple(n.strip() for n in text.lstrip("+").split(",") if n.strip())
    if not names:
        raise UsageError(f"--controllers is empty; choose from {', '.join(CONTROLLER_NAMES)}")
    bad = [n for n in names if n not in CONTROLLER_NAMES]
    if bad:
        raise UsageError(f"unknown controller(s) {', '.join(bad)}; choose from {', '.join(CONTROLLER_NAMES)}")
    if len(set(names)) != len(names):
        raise UsageError("--controllers names a controller twice")
    return add, names


def controllers_for(choice: tuple[bool, tuple[str, ...]] | None, defaults: tuple[str, ...]) -> tuple[str, ...]:
    if choice is None:
        return defaults
    add, names = choice
    return defaults + tuple(n for n in names if n not in defaults) if add else names


def check_args(args):
    if args.experiment not in EXPERIMENTS:
        raise UsageError(f"unknown experiment {args.experiment!r}; choose one of {', '.join(EXPERIMENTS)}")
    if args.config not in CONFIG_NAMES:
        raise UsageError(f"unknown config {args.config!r}; choose one of {', '.join(CONFIG_NAMES)}")
    controllers = parse_controllers(args.controllers)
    if args.duration is not None and not (math.isfinite(args.duration) and 0.0 < args.duration <= MAX_DURATION_S):
        raise UsageError(f"--duration must be a number of seconds in (0, {MAX_DURATION_S:.0f}], got {args.duration}")
    if args.duration is not None and args.duration < 0.01:
        raise UsageError("--duration must be at least 0.01 s (10 ticks) for any metric to mean something")
    if args.runs < 1:
        raise UsageError(f"--runs must be ≥ 1, got {args.runs}")
    if args.seed < 0:
        raise UsageError(f"--seed must be ≥ 0, got {args.seed}")
    if args.scheduler is not None and args.experiment not in ("montecarlo", "all"):
        raise UsageError("--scheduler runs Monte-Carlo studies only: use it with `montecarlo` or `all`")
    if args.scheduler is None and args.chunk_runs is not None:
        raise UsageError("--chunk-runs sizes the tasks of a cluster: it needs --scheduler")
    if args.chunk_runs is not None and args.chunk_runs < 1:
        raise UsageError(f"--chunk-runs must be ≥ 1, got {args.chunk_runs}")
    if not (math.isfinite(args.connect_timeout) and args.connect_timeout > 0):
        raise UsageError(f"--connect-timeout must be a positive number of seconds, got {args.connect_timeout}")
    out = args.out if args.out is not None else Path("results") / args.config
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a directory")
    return controllers, out


def run_experiment(args) -> int:
    try:
        controllers, out = check_args(args)
    except UsageError as e:
        print(f"flightstack experiment: error: {e}", file=sys.stderr)
        return 2
    client = None
    if args.scheduler is not None:  # first: an unreachable cluster must fail before anything is written
        from flightstack.experiment.cluster import ClusterError, connect

        try:
            client = connect(args.scheduler, args.connect_timeout)
        except ClusterError as e:
            print(f"flightstack experiment: error: {e}", file=sys.stderr)
            return 2
    try:
        return _run(args, controllers, out, client)
    finally:
        if client is not None:
            client.close()


def _run(args, controllers, out, client) -> int:
    from flightstack.experiment.driver import run_scenario
    from flightstack.experiment.montecarlo import BASE_SCENARIO
    from flightstack.experiment.scenarios import scenario
    from flightstack.experiment.table import scenario_table

    if controllers is None and args.experiment == "all":
        controllers = (True, ("px4pid",))  # RESULTS.md compares NTSMC with the PX4-style baseline

    progress = False if args.no_progress else None
    names = SCENARIO_NAMES if args.experiment == "all" else (() if args.experiment == "montecarlo" else
                                                             (args.experiment,))
    for name in names:
        chosen = controllers_for(controllers, scenario(name).controllers)
        outcome = run_scenario(name, args.config, chosen, args.duration, args.seed, out, progress)
        print(scenario_table(outcome.metrics))
        print(f"→ {outcome.out_dir}\n")
    if args.experiment in ("montecarlo", "all"):
        from flightstack.experiment.montecarlo import run_montecarlo

        chosen = controllers_for(controllers, scenario(BASE_SCENARIO).controllers)
        if client is None:
            mc = run_montecarlo(args.config, chosen, args.duration, args.seed, args.runs, out, progress)
        else:
            from flightstack.experiment.cluster import DEFAULT_CHUNK_RUNS, run_montecarlo_cluster

            try:
                mc = run_montecarlo_cluster(client, args.config, chosen, args.duration, args.seed, args.runs, out,
                                            args.chunk_runs or DEFAULT_CHUNK_RUNS, progress, args.scheduler)
            except Exception as e:  # a chunk failed for good (it raised RETRIES + 1 times or killed its workers)
                print(f"flightstack experiment: error: the Monte-Carlo study on {args.scheduler} failed, nothing "
                      f"was written: {type(e).__name__}: {e}", file=sys.stderr)
                return 1
            print(f"{mc.metrics['cluster']['runs_per_s']:.1f} runs/s on {mc.metrics['cluster']['workers']} workers")
        print(mc.table)
        print(f"→ {mc.out_dir}\n")
    if args.experiment == "all":
        from flightstack.experiment.hga_sweep import run_hga_sweep
        from flightstack.experiment.results import write_results_file

        run_hga_sweep(args.config, args.seed, out / "s1")

        path = write_results_file([out], out / "RESULTS.md")
        print(f"claims checked → {path}")
    return 0


def write_results(args) -> int:
    from flightstack.experiment.results import write_results_file

    missing = [d for d in args.dirs if not any((d / sc / "metrics.json").exists() for sc in SCENARIO_NAMES)]
    if missing:
        print(f"flightstack results: error: no experiment output in {', '.join(map(str, missing))} "
              "(run `flightstack experiment all --out DIR` first)", file=sys.stderr)
        return 2
    path = write_results_file(args.dirs, args.output)
    print(f"wrote {path}")
    return 0
