"""The simulator's own per-tick log: ground truth, wrench and rotor speeds, written as it flies.

Format: one JSON header line (columns, dt), then little-endian float64 rows. Written through a buffer and
flushed every second of simulated time, so a run that is killed loses at most that second.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

from flightmath.state import PlantState

COLUMNS = ("t", "x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r",
           "thrust", "tau_x", "tau_y", "tau_z", "omega1", "omega2", "omega3", "omega4",
           "cmd1", "cmd2", "cmd3", "cmd4")
_ROW = struct.Struct("<" + "d" * len(COLUMNS))


class StateLog:
    def __init__(self, path: Path, flush_every: int = 1000):
        self.path = Path(path)
        self._f = open(self.path, "wb")
        self._f.write((json.dumps({"format": "flightstack-statelog-1", "columns": COLUMNS}) + "\n").encode())
        self._buf = bytearray()
        self._n = 0
        self._flush_every = flush_every

    def write(self, t_s: float, state: PlantState, wrench: tuple, speeds: tuple, commands: tuple) -> None:
        """One row: the plant state (body velocity: the u, v, w columns) and what acted on it."""
        self._buf += _ROW.pack(t_s, *state, *wrench, *speeds, *commands)
        self._n += 1
        if self._n % self._flush_every == 0:
            self.flush()

    def flush(self) -> None:
        buf, self._buf = self._buf, bytearray()  # taken first: rows are written once, whatever interrupts this
        self._f.write(buf)
        self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self.flush()
            self._f.close()


def read_log(path: Path) -> np.ndarray:
    """→ a structured array with one field per column (a trailing partial row is dropped)."""
    raw = Path(path).read_bytes()
    header, _, body = raw.partition(b"\n")
    columns = json.loads(header)["columns"]
    n = len(body) // (8 * len(columns))
    data = np.frombuffer(body[: n * 8 * len(columns)], dtype="<f8").reshape(n, len(columns))
    return np.rec.fromarrays(data.T, names=columns)
