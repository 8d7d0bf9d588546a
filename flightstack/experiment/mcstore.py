"""A Monte-Carlo study's output directory while its runs arrive, in any order, a chunk at a time.

Each chunk's records go to a spool file (one JSON record a line) in the hidden staging directory as soon as they
arrive, and their metric values into one float array per metric (indexed by run, NaN for none), so a study of
10⁵ runs never holds its records at once. At the end runs.json is written by streaming the spool files in the
order of the runs: byte for byte what `json.dumps({"draws": …, "runs": {controller: [records]}})` gives, the format
every reader already reads. Then metrics.json and the box plots, and the directory is renamed into place; a study
that fails leaves nothing (the staging directory is removed).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from flightstack.experiment.driver import make_staging_dir

GROUPS = ("channels", "inputs", "sigma")


class _Values:
    """One controller's metric values, by run index."""

    def __init__(self, runs: int):
        self.runs = runs
        self.ok = np.zeros(runs, dtype=bool)  # not diverged and has metrics (what summarise counts)
        self.diverged = 0
        self.layout: dict[str, dict[str, tuple[str, ...]]] | None = None  # group → channel → keys, of the first ok run
        self.first_ok = runs
        self.values: dict[tuple[str, str, str], np.ndarray] = {}

    def add(self, start: int, records: list[dict]) -> None:
        for i, r in enumerate(records, start):
            self.diverged += bool(r["diverged"])
            if r["diverged"] or "channels" not in r:
                continue
            self.ok[i] = True
            if i < self.first_ok:  # the layout summarise would take (its ok[0])
                self.first_ok = i
                self.layout = {g: {ch: tuple(r[g][ch]) for ch in r[g]} for g in GROUPS if g in r}
            for g in GROUPS:
                for ch, ms in r.get(g, {}).items():
                    for k, v in ms.items():
                        arr = self.values.get((g, ch, k))
                        if arr is None:
                            arr = self.values[(g, ch, k)] = np.full(self.runs, np.nan)
                        if v is not None:
                            arr[i] = v

    def column(self, group: str, ch: str, key: str) -> np.ndarray:
        """The values of the ok runs that have one, in run order (what summarise's _stats is given)."""
        arr = self.values.get((group, ch, key))
        if arr is None:
            return np.empty(0)
        v = arr[self.ok]
        return v[~np.isnan(v)]

    def summary(self, stats) -> dict:
        out: dict = {}
        for group in GROUPS:
            if self.layout is None or group not in self.layout:
                out[group] = None
                continue
            out[group] = {ch: {k: stats(self.column(group, ch, k).tolist()) for k in keys}
                          for ch, keys in self.layout[group].items()}
        return out


class StudyStore:
    def __init__(self, out_root: Path, controllers, runs: int):
        out_root.mkdir(parents=True, exist_ok=True)
        self.out_root, self.controllers, self.runs = out_root, tuple(controllers), runs
        self.tmp = make_staging_dir(out_root, "montecarlo")
        self.spool = self.tmp / ".chunks"
        self.spool.mkdir()
        self.values = {c: _Values(runs) for c in self.controllers}
        self.chunks: dict[str, dict[int, tuple[int, Path]]] = {c: {} for c in self.controllers}
        self.wall_s = dict.fromkeys(self.controllers, 0.0)
        self.vehicle_steps = dict.fromkeys(self.controllers, 0)

    def add(self, chunk: dict) -> int:
        """A chunk's result (montecarlo.run_chunk) → how many runs it held. A chunk seen twice counts once."""
        c, start, records = chunk["controller"], chunk["start"], chunk["runs"]
        if start in self.chunks[c]:
            return 0
        path = self.spool / f"{self.controllers.index(c)}-{start:09d}.jsonl"
        with open(path, "w") as f:
            for r in records:
                f.write(json.dumps(r, allow_nan=False) + "\n")
        self.chunks[c][start] = (start + len(records), path)
        self.values[c].add(start, records)
        self.wall_s[c] += chunk["wall_s"]
        self.vehicle_steps[c] += chunk["vehicle_steps"]
        return len(records)

    def missing(self) -> list[str]:
        out = []
        for c in self.controllers:
            at = 0
            for start in sorted(self.chunks[c]):
                if start != at:
                    break
                at = self.chunks[c][start][0]
            if at != self.runs:
                out.append(f"{c} from run {at}")
        return out

    def controller_metrics(self, stats) -> dict:
        out = {}
        for c in self.controllers:
            v, wall = self.values[c], self.wall_s[c]
            out[c] = {"diverged": v.diverged, "diverged_fraction": v.diverged / self.runs, "wall_s": wall,
                      "vehicle_steps_per_s": self.vehicle_steps[c] / wall if wall > 0 else None,
                      "distribution": v.summary(stats)}
        return out

    def _write_runs(self, path: Path, draws: dict) -> None:
        with open(path, "w") as f:
            f.write('{"draws": ' + json.dumps(draws, allow_nan=False) + ', "runs": {')
            for n, c in enumerate(self.controllers):
                f.write((", " if n else "") + json.dumps(c) + ": [")
                first = True
                for start in sorted(self.chunks[c]):
                    with open(self.chunks[c][start][1]) as chunk:
                        for line in chunk:
                            f.write(("" if first else ", ") + line.rstrip("\n"))
                            first = False
                f.write("]")
            f.write("}}\n")

    def commit(self, metrics: dict, draws: dict) -> Path:
        from flightstack.experiment.figures_mc import write_boxplots

        missing = self.missing()
        if missing:
            raise RuntimeError(f"the study is missing runs: {', '.join(missing)}")
        (self.tmp / "metrics.json").write_text(json.dumps(metrics, indent=2, allow_nan=False) + "\n")
        self._write_runs(self.tmp / "runs.json", draws)
        shutil.rmtree(self.spool)
        write_boxplots(self.tmp / "boxplots.png", self.controllers, self.panel_values, metrics)
        final = self.out_root / "montecarlo"
        if final.exists():
            old = Path(tempfile.mkdtemp(prefix=".montecarlo-old-", dir=self.out_root))
            os.replace(final, old / "montecarlo")
            shutil.rmtree(old, ignore_errors=True)
        os.replace(self.tmp, final)
        return final

    def panel_values(self, controller: str, group: str, ch: str, key: str) -> tuple[list[float], int]:
        v = self.values[controller]
        return v.column(group, ch, key).tolist(), v.diverged

    def abort(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)
