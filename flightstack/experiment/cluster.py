"""Monte-Carlo on a Dask cluster: `flightstack experiment montecarlo --runs N --scheduler ADDRESS`.

The study is cut into chunks of `--chunk-runs` runs per controller, each a Dask task (montecarlo.run_chunk) that
any worker may run: a run's draws and noise depend only on the study's seed and the run's index, so the results
are bit for bit those of the local path whatever the number of workers or the chunking. Chunks are gathered as
they complete (distributed.as_completed), with one progress bar over the cluster, and spooled to disk at once
(flightstack.experiment.mcstore), so a finished chunk is kept whatever happens to the worker that ran it. A worker
that dies takes only its unfinished chunks with it: the scheduler runs them again on another worker (up to
`distributed.scheduler.allowed-failures` workers lost per chunk, then the study fails); a chunk that raises is
retried `RETRIES` times. A study that fails writes nothing.

Workers must have the same flightstack (and numpy) installed as the client: tasks are sent by reference to
flightstack.experiment.montecarlo.run_chunk. This module is the only one that imports dask, and only for
`--scheduler`.
"""

from __future__ import annotations

import time
from pathlib import Path

RETRIES = 2
DEFAULT_CHUNK_RUNS = 100  # ≈ 140 MB of float32 records per task for S2's 25 s


class ClusterError(RuntimeError):
    """The cluster cannot be used (bad address, no scheduler answers, the extra is not installed)."""


def connect(address: str, timeout_s: float):
    """A distributed.Client on the scheduler at `address`, or ClusterError saying why not."""
    try:
        from distributed import Client
    except ImportError as e:
        raise ClusterError(f"--scheduler needs Dask distributed, which is not installed ({e}); install it with "
                           "`pip install 'flightstack[cluster]'`") from None
    from distributed.comm import get_address_host_port
    from distributed.comm.addressing import parse_address
    from distributed.comm.registry import get_backend

    try:  # a malformed address is told as such, before a Client is half made of it
        get_backend(parse_address(address)[0])
        get_address_host_port(address)
    except (ValueError, TypeError) as e:
        raise ClusterError(f"--scheduler {address!r} is not a scheduler address such as tcp://HOST:8786 "
                           f"({e})") from None
    try:
        return Client(address, timeout=f"{timeout_s}s", set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as e:
        raise ClusterError(f"no Dask scheduler answers at {address!r} within {timeout_s:g} s ({e})") from None


def run_montecarlo_cluster(client, config: str, controllers, duration_s, seed: int, runs: int, out_root: Path,
                           chunk_runs: int = DEFAULT_CHUNK_RUNS, show_progress=None, address: str | None = None):
    from distributed import as_completed

    from flightstack.experiment.mcstore import StudyStore
    from flightstack.experiment.montecarlo import (
        BASE_SCENARIO,
        MonteCarloOutcome,
        _stats,
        run_chunk,
        scenario,
        study_draws,
        study_metrics,
        table,
    )
    from flightstack.experiment.progress import Progress

    sc = scenario(BASE_SCENARIO)
    controllers = tuple(controllers or sc.controllers)
    duration = duration_s if duration_s is not None else sc.duration_s
    chunks = [(c, a, min(a + chunk_runs, runs)) for c in controllers for a in range(0, runs, chunk_runs)]
    store = StudyStore(out_root, controllers, runs)
    futures = []
    t0 = time.perf_counter()
    try:
        futures = [client.submit(run_chunk, c, config, seed, runs, duration, a, b, retries=RETRIES, pure=False)
                   for c, a, b in chunks]
        bar = Progress(runs * len(controllers), f"montecarlo on {len(client.scheduler_info().get('workers', {}))}"
                       " workers", enabled=False if show_progress is False else None)
        for fut in as_completed(futures, loop=client.loop):
            chunk = fut.result()  # a chunk that failed for good raises here, and the study is abandoned
            bar.advance(store.add(chunk))
            fut.release()  # its records are on disk now: the cluster need not keep them
        bar.close()
        wall = time.perf_counter() - t0
        metrics = study_metrics(config, seed, runs, duration)
        metrics["controllers"] = store.controller_metrics(_stats)
        metrics["cluster"] = {"scheduler": address, "workers": len(client.scheduler_info().get("workers", {})),
                              "chunk_runs": chunk_runs, "chunks": len(chunks), "wall_s": wall,
                              "runs_per_s": runs * len(controllers) / wall if wall > 0 else None}
        out_dir = store.commit(metrics, study_draws(seed, runs))
    except BaseException:
        store.abort()
        for f in futures:
            f.cancel()
        raise
    return MonteCarloOutcome(metrics, table(metrics), out_dir)

