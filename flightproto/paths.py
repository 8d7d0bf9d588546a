"""Where a vehicle instance keeps its files, written once for the core, the ground station and the tools:
`$XDG_DATA_HOME/flightstack/instance-I/` (XDG's default `~/.local/share` when the variable is unset or empty) —
parameters (params.json), logs, the MAVLink signing key (flightproto.signing)."""

from __future__ import annotations

import os
from pathlib import Path


def data_home() -> Path:
    """$XDG_DATA_HOME, or ~/.local/share (the XDG base-directory default)."""
    return Path(os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share")


def data_dir(instance: int) -> Path:
    """The instance's own directory: $XDG_DATA_HOME/flightstack/instance-I (not created here)."""
    return data_home() / "flightstack" / f"instance-{instance}"
