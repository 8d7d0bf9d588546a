"""Monte-Carlo on a Dask cluster (`flightstack experiment montecarlo --scheduler ADDRESS`): the same study, bit
for bit, on the local path and on real local clusters of 1 and 2 workers with different chunkings; a worker
that dies mid-study; a scheduler that does not answer; the default path never imports dask."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest
from distributed import Client, LocalCluster

from flightstack.cli import main
from flightstack.experiment.cluster import run_montecarlo_cluster
from flightstack.experiment.montecarlo import run_montecarlo, summarise
from tests.netutil import free_tcp_port

CONFIG, CONTROLLERS, SEED, RUNS, DURATION = "realistic", ("ntsmc", "sosmc"), 3, 6, 0.1  # realistic: sensor noise


def cluster(workers: int) -> LocalCluster:
    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=False, dashboard_address=None,
                        protocol="tcp://", host="127.0.0.1", scheduler_port=0)


def study(out) -> tuple[bytes, dict]:
    m = json.loads((out / "montecarlo" / "metrics.json").read_text())
    return (out / "montecarlo" / "runs.json").read_bytes(), {c: v["distribution"] for c, v in m["controllers"].items()}


@pytest.fixture(scope="module")
def local_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    run_montecarlo(CONFIG, CONTROLLERS, DURATION, SEED, RUNS, out)
    return study(out)


@pytest.mark.parametrize(("workers", "chunk_runs"), [(1, 4), (2, 1)])
def test_a_cluster_flies_the_local_study_bit_for_bit(local_study, tmp_path, workers, chunk_runs):
    with cluster(workers) as cl, Client(cl, set_as_default=False) as client:
        assert len(client.scheduler_info()["workers"]) == workers
        out = run_montecarlo_cluster(client, CONFIG, CONTROLLERS, DURATION, SEED, RUNS, tmp_path, chunk_runs,
                                     show_progress=False, address=cl.scheduler_address)
    runs_json, dist = study(tmp_path)
    assert runs_json == local_study[0]  # every run's draws and every metric of every run, byte for byte
    assert dist == local_study[1]
    assert out.metrics["cluster"]["chunks"] == len(CONTROLLERS) * -(-RUNS // chunk_runs)
    # runs.json keeps the format its readers know: one JSON document, as json.dumps writes it
    doc = json.loads(runs_json)
    assert json.dumps(doc) + "\n" == runs_json.decode()
    assert set(doc["runs"]) == set(CONTROLLERS) and all(len(v) == RUNS for v in doc["draws"].values())
    for c in CONTROLLERS:  # the streamed summary is the one summarise() makes of the whole list
        assert dist[c] == summarise(doc["runs"][c])
    assert sorted(p.name for p in (tmp_path / "montecarlo").iterdir()) == ["boxplots.png", "metrics.json",
                                                                              "runs.json"]


def test_a_worker_that_dies_mid_study_loses_nothing(local_study, tmp_path):
    """A worker process busy with a chunk is killed (SIGKILL) as it runs: the chunk runs on the other worker."""
    killed = []
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, protocol="tcp://",
                      host="127.0.0.1", scheduler_port=0) as cl, Client(cl, set_as_default=False) as client:
        pids = client.run(os.getpid)

        def kill_a_busy_worker():
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline:
                busy = [w for w, keys in client.processing().items() if keys]
                if busy and list(tmp_path.glob(".montecarlo-*/.chunks/*.jsonl")):  # mid-study: one chunk done
                    killed.append((busy[0], client.processing()[busy[0]]))
                    os.kill(pids[busy[0]], signal.SIGKILL)
                    return
                time.sleep(0.005)

        killer = threading.Thread(target=kill_a_busy_worker)
        killer.start()
        run_montecarlo_cluster(client, CONFIG, CONTROLLERS, DURATION, SEED, RUNS, tmp_path, 1, show_progress=False)
        killer.join()
        assert killed and killed[0][1], "no worker was killed while it ran a chunk"
        assert killed[0][0] not in client.scheduler_info()["workers"]  # its nanny starts a new one, on a new port
    assert study(tmp_path) == local_study


@pytest.mark.parametrize("case", ["nothing listens", "malformed"])
def test_a_scheduler_that_does_not_answer_is_named_and_nothing_is_written(tmp_path, capsys, case):
    address = f"tcp://127.0.0.1:{free_tcp_port()}" if case == "nothing listens" else "127.0.0.1"  # no port
    out = tmp_path / "out"
    t0 = time.monotonic()
    rc = main(["experiment", "montecarlo", "--runs", "2", "--duration", "0.05", "--out", str(out), "--no-progress",
               "--scheduler", address, "--connect-timeout", "0.5"])
    err = capsys.readouterr().err
    assert rc == 2
    said = "no Dask scheduler answers" if case == "nothing listens" else "is not a scheduler address"
    assert address in err and said in err and "Traceback" not in err
    assert time.monotonic() - t0 < 5
    assert not out.exists() or not any(out.rglob("*"))


def test_the_command_line_runs_on_a_scheduler(local_study, tmp_path, capsys):
    with cluster(1) as cl:
        rc = main(["experiment", "montecarlo", "--config", CONFIG, "--controllers", ",".join(CONTROLLERS),
                   "--seed", str(SEED), "--runs", str(RUNS), "--duration", str(DURATION), "--out", str(tmp_path),
                   "--no-progress", "--scheduler", cl.scheduler_address, "--chunk-runs", "5"])
    assert rc == 0, capsys.readouterr().err
    assert "runs/s on 1 workers" in capsys.readouterr().out
    assert study(tmp_path) == local_study


def test_the_default_path_does_not_import_dask(tmp_path):
    code = ("import sys; from flightstack.cli import main; "
            f"rc = main(['experiment', 'montecarlo', '--controllers', 'ntsmc', '--runs', '2', '--duration', '0.02', "
            f"'--out', {str(tmp_path)!r}, '--no-progress']); "
            "print(rc, sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "0 []"
    assert (tmp_path / "montecarlo" / "runs.json").exists()


def test_a_chunk_that_fails_for_good_is_retried_then_the_study_writes_nothing(tmp_path, capsys, monkeypatch):
    import flightstack.experiment.montecarlo as mc
    from flightstack.experiment.cluster import RETRIES

    fly, tries, out = mc.run_chunk, tmp_path / "tries", tmp_path / "out"

    def run_chunk(controller, config, seed, runs, duration, start, stop):  # sent to the workers by value
        if controller == "sosmc" and start == 2:
            with open(tries, "a") as f:
                f.write("try\n")
            raise RuntimeError("this chunk always fails")
        return fly(controller, config, seed, runs, duration, start, stop)

    monkeypatch.setattr(mc, "run_chunk", run_chunk)
    with cluster(2) as cl:
        rc = main(["experiment", "montecarlo", "--controllers", ",".join(CONTROLLERS), "--runs", "4", "--duration",
                   str(DURATION), "--out", str(out), "--no-progress", "--scheduler", cl.scheduler_address,
                   "--chunk-runs", "1"])
    err = capsys.readouterr().err
    assert rc == 1
    assert cl.scheduler_address in err and "this chunk always fails" in err and "nothing was written" in err
    assert tries.read_text().count("try") == RETRIES + 1
    assert not any(out.rglob("*")), list(out.rglob("*"))  # the chunks that did finish are gone too
