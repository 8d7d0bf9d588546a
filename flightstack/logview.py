"""`flightstack log FILE [--plot OUT.png] [--json]`: summarise a run's log, and plot it.

Two kinds of log, told apart by their first bytes:
- the core's 1 kHz `.corelog` (flightcore/flightlog.py): duration, ticks, gaps/repeats/restarts of the
  clock, armed time, modes, maximum altitude, distance flown, tracking-error RMSE per axis, maximum tilt,
  saturation share; the plot shows position against reference, tracking error, thrust and torques and the
  rotor commands;
- a MAVLink `.tlog` (the GCS link's traffic, read with pymavlink): messages by type, duration (wall clock),
  modes seen, armed periods, STATUSTEXTs; the plot shows altitude and position from GLOBAL_POSITION_INT and
  LOCAL_POSITION_NED;
- a ULog `.ulg` (the core's per-flight log in PX4's format, flightcore/io/ulog.py; or PX4's own), read with pyulog:
  duration, info, topics with their rates, parameters (and those changed in flight), logged messages, maximum
  altitude from vehicle_local_position; the plot shows altitude and, where logged, the controller's tracking error.

Bad input (no such file, not a log, a header cut off) is one line on stderr and exit code 2. A log cut off
after its header is summarised from its whole records, says it was truncated, and exits 0.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import sys
from pathlib import Path

import numpy as np

from flightcore.io import flightlog
from flightproto.modes import PX4_NAMES, Mode, mode_from_custom

DISTANCE_DECIMATION = 100  # distance flown from positions 0.1 s apart: sensor noise at 1 kHz is no flight


class BadLog(Exception):
    pass


def add_parser(sub) -> None:
    p = sub.add_parser("log", help="summarise a run's log (.corelog of the 1 kHz tick, a .tlog, a .ulg) and plot it",
                       description="Summarise a flight log: the core's .corelog, a MAVLink .tlog or a ULog .ulg.")
    p.add_argument("file", type=Path, metavar="FILE", help="a .corelog, .tlog or .ulg")
    p.add_argument("--plot", type=Path, default=None, metavar="OUT.png", help="also draw the log to this image")
    p.add_argument("--json", action="store_true", help="print the summary as JSON instead of text")
    p.set_defaults(handler=run)


def run(args) -> int:
    path: Path = args.file
    try:
        if not path.exists():
            raise BadLog(f"{path}: no such file")
        if not path.is_file():
            raise BadLog(f"{path}: not a file")
        if flightlog.is_core_log(path):
            log = flightlog.read_core_log(path)
            summary = core_summary(log)
            text = core_text(summary)
            plot = plot_core
            data = log
        elif is_ulog(path):
            data = read_ulog(path)
            summary = ulog_summary(data)
            text = ulog_text(summary)
            plot = plot_ulog
        else:
            data = read_tlog(path)
            summary = tlog_summary(data)
            text = tlog_text(summary)
            plot = plot_tlog
    except BadLog as e:
        return _fail(str(e))
    except flightlog.LogError as e:
        return _fail(str(e))
    except OSError as e:
        return _fail(f"{path}: {e.strerror or e}")
    if args.plot is not None:
        try:
            plot(data, args.plot)
        except OSError as e:
            return _fail(f"cannot write the plot {args.plot}: {e.strerror or e}")
        summary["plot"] = str(args.plot)
    if args.json:
        print(json.dumps(summary, indent=2, default=_jsonable))
    else:
        print(text + (f"\nplot written to {args.plot}" if args.plot is not None else ""))
    return 0


def _fail(text: str) -> int:
    print(f"flightstack log: error: {text}", file=sys.stderr)
    return 2


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    raise TypeError(type(v).__name__)


def _finite(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


# --- the core's log -----------------------------------------------------------------------------------


def _segments(t: np.ndarray) -> list[slice]:
    """Runs of the clock between restarts (t going back)."""
    cuts = np.flatnonzero(np.diff(t) < 0) + 1
    edges = [0, *cuts.tolist(), len(t)]
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def core_summary(log: flightlog.CoreLog) -> dict:
    d = log.data
    tick_us = int(log.meta.get("tick_us") or 1000)
    t = d["t_us"].astype(np.int64)
    n = len(d)
    s: dict = {"file": str(log.path), "kind": "corelog", "format_version": log.header.get("version"),
               "meta": log.meta, "ticks": n, "closed_cleanly": log.closed,
               "truncated": bool(log.truncated_bytes), "truncated_bytes": log.truncated_bytes, "notes": log.notes}
    if n == 0:
        s.update(duration_s=0.0, segments=0)
        return s
    dt = np.diff(t)
    segs = _segments(t)
    within = dt[dt >= 0]
    gaps = within > tick_us
    s["t_first_s"], s["t_last_s"] = t[0] / 1e6, t[-1] / 1e6
    s["segments"] = len(segs)
    s["restarts"] = int(np.sum(dt < 0))
    s["repeats"] = int(np.sum(dt == 0))
    s["gaps"] = int(np.sum(gaps))
    s["missing_ticks"] = int(np.sum(within[gaps] // tick_us - 1))
    # Each tick stands for the tick_us that follows it: n gap-free ticks cover n·tick_us.
    s["duration_s"] = sum(int(t[g][-1] - t[g][0]) + tick_us for g in segs) / 1e6
    armed = (d["flags"] & flightlog.ARMED) != 0
    na = int(armed.sum())
    s["armed_ticks"] = na
    s["armed_s"] = na * tick_us / 1e6
    s["armed_share"] = na / n
    s["modes"] = [PX4_NAMES.get(Mode(m), str(m)) if m in Mode._value2member_map_ else str(m)
                  for m in _in_order(d["mode"][armed] if na else d["mode"])]
    z = d["z"].astype(float)
    s["max_altitude_m"] = _finite(np.nanmax(z)) if np.isfinite(z).any() else None
    pos = np.stack([d["x"], d["y"], d["z"]], axis=1).astype(float)
    dist = horiz = 0.0
    for g in segs:
        p = pos[g]
        idx = np.unique(np.r_[np.arange(0, len(p), DISTANCE_DECIMATION), len(p) - 1])
        step = np.diff(p[idx], axis=0)
        step = step[np.all(np.isfinite(step), axis=1)]
        dist += float(np.sum(np.linalg.norm(step, axis=1)))
        horiz += float(np.sum(np.linalg.norm(step[:, :2], axis=1)))
    s["distance_m"], s["horizontal_distance_m"] = dist, horiz
    tilt = np.degrees(np.arccos(np.clip(np.cos(d["phi"].astype(float)) * np.cos(d["theta"].astype(float)),
                                        -1.0, 1.0)))
    s["max_tilt_deg"] = _finite(np.nanmax(tilt)) if np.isfinite(tilt).any() else None
    track = armed & np.isfinite(d["ref_x"]) & np.isfinite(d["ref_z"])
    s["tracked_ticks"] = int(track.sum())
    rmse = {}
    if track.any():
        for axis in ("x", "y", "z"):
            e = d[axis][track].astype(float) - d["ref_" + axis][track]
            rmse[axis + "_m"] = float(np.sqrt(np.mean(e * e)))
        e = np.degrees(_wrap(d["psi"][track].astype(float) - d["ref_yaw"][track]))
        rmse["yaw_deg"] = float(np.sqrt(np.mean(e * e)))
        e3 = pos[track] - np.stack([d["ref_x"], d["ref_y"], d["ref_z"]], axis=1)[track]
        s["max_position_error_m"] = float(np.max(np.linalg.norm(e3, axis=1)))
    s["tracking_rmse"] = rmse
    sat = armed & ((d["flags"] & flightlog.SATURATED) != 0)
    s["saturated_ticks"] = int(sat.sum())
    s["saturation_share"] = float(sat.sum() / na) if na else 0.0
    s["nonfinite_ticks"] = int(np.sum((d["flags"] & flightlog.NONFINITE) != 0))
    if armed.any():
        s["max_thrust_n"] = _finite(np.nanmax(d["thrust"][armed]))
    return s


def _in_order(values: np.ndarray) -> list[int]:
    """Distinct values in the order they first appear."""
    _, first = np.unique(values, return_index=True)
    return [int(values[i]) for i in sorted(first)]


def _f(v, fmt: str, unit: str = "") -> str:
    return "—" if v is None else f"{v:{fmt}}{unit}"


def core_text(s: dict) -> str:
    m = s["meta"]
    who = ", ".join(str(m[k]) for k in ("controller", "config") if m.get(k))
    state = ("TRUNCATED (a record cut off; every whole record read)" if s["truncated"] else
             "closed cleanly" if s["closed_cleanly"] else "not closed cleanly (crash or kill?)")
    lines = [f"core log {s['file']} (format {s['format_version']}{', ' + who if who else ''}): {state}"]
    if s["ticks"] == 0:
        lines.append("no ticks recorded")
        return "\n".join(lines + [f"note: {n}" for n in s["notes"]])
    lines.append(f"ticks {s['ticks']}, t = {s['t_first_s']:.3f} … {s['t_last_s']:.3f} s, duration "
                 f"{s['duration_s']:.3f} s; gaps {s['gaps']} ({s['missing_ticks']} ticks missing), repeats "
                 f"{s['repeats']}, restarts {s['restarts']}")
    lines.append(f"armed {s['armed_s']:.3f} s ({100 * s['armed_share']:.1f} %); modes "
                 f"{', '.join(s['modes']) or '—'}")
    lines.append(f"max altitude {_f(s['max_altitude_m'], '.2f', ' m')}, distance flown {s['distance_m']:.2f} m "
                 f"(horizontal {s['horizontal_distance_m']:.2f} m), max tilt {_f(s['max_tilt_deg'], '.1f', '°')}")
    r = s["tracking_rmse"]
    if r:
        lines.append(f"tracking RMSE while armed: x {r['x_m']:.3f} m, y {r['y_m']:.3f} m, z {r['z_m']:.3f} m, "
                     f"yaw {r['yaw_deg']:.2f}°; max position error {s['max_position_error_m']:.3f} m")
    else:
        lines.append("tracking RMSE: — (never armed)")
    lines.append(f"saturated {100 * s['saturation_share']:.1f} % of armed ticks ({s['saturated_ticks']}); "
                 f"non-finite outputs {s['nonfinite_ticks']}")
    return "\n".join(lines + [f"note: {n}" for n in s["notes"]])


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_core(log: flightlog.CoreLog, out: Path) -> None:
    plt = _pyplot()
    d = log.data
    step = max(1, len(d) // 200_000)  # a long log: every k-th tick is plenty for a picture
    d = d[::step]
    t = d["t_us"] / 1e6
    fig, ax = plt.subplots(5, 1, figsize=(11, 14), sharex=True)
    colours = {"x": "C0", "y": "C1", "z": "C2"}
    for a in "xyz":
        ax[0].plot(t, d[a], colours[a], lw=1, label=a)
        ax[0].plot(t, d["ref_" + a], colours[a], lw=1, ls="--", label=f"{a} ref")
    ax[0].set_ylabel("position NWU (m)")
    ax[0].set_title(f"{log.path.name}: position against reference")
    for a in "xyz":
        ax[1].plot(t, d[a] - d["ref_" + a], colours[a], lw=0.8, label=f"e{a}")
    ax[1].set_ylabel("tracking error (m)")
    ax[2].plot(t, d["thrust"], "k", lw=0.8, label="T")
    ax[2].set_ylabel("thrust (N)")
    for name, c in (("tau_x", "C0"), ("tau_y", "C1"), ("tau_z", "C2")):
        ax[3].plot(t, d[name], c, lw=0.6, label=name)
    ax[3].set_ylabel("torque (N·m)")
    for i in range(1, 5):
        ax[4].plot(t, d[f"u{i}"], lw=0.6, label=f"rotor {i}")
    ax[4].set_ylabel("rotor command")
    ax[4].set_xlabel("simulated time (s)")
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(loc="upper right", fontsize=7, ncol=3)
    fig.tight_layout()
    try:
        fig.savefig(out, dpi=90)
    finally:
        plt.close(fig)


# --- a MAVLink .tlog ------------------------------------------------------------------------------------


def _tlog_cut_off(path: Path) -> int:
    """Bytes of a last frame cut off (0: the frames walk to the end, or the walk lost its way and cannot tell).
    A .tlog is [8-byte time][frame] …; an incoming datagram may hold several frames, where the walk stops."""
    raw = path.read_bytes()
    pos, size = 0, len(raw)
    while pos < size:
        if size - pos < 10:
            return size - pos
        magic, length = raw[pos + 8], raw[pos + 9]
        if magic == 0xFE:
            total = 8 + 8 + length
        elif magic == 0xFD:
            if size - pos < 11:
                return size - pos
            total = 8 + 12 + length + (13 if raw[pos + 10] & 1 else 0)
        else:
            return 0
        if pos + total > size:
            return size - pos
        pos += total
    return 0


def read_tlog(path: Path) -> dict:
    try:
        from pymavlink import mavutil
    except ImportError as e:  # pragma: no cover - a dependency
        raise BadLog(f"reading a .tlog needs pymavlink ({e})") from None
    if path.stat().st_size == 0:
        raise BadLog(f"{path}: empty file")
    try:  # pymavlink's .tlog reader, robust to garbage (mavlink_connection picks a reader by the file's name)
        with contextlib.redirect_stdout(io.StringIO()):
            mlog = mavutil.mavlogfile(str(path), robust_parsing=True)
    except Exception as e:  # pymavlink raises what it likes on files it cannot open
        raise BadLog(f"{path}: cannot open as a MAVLink log ({e})") from None
    msgs: list = []
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # pymavlink prints about bad bytes
            bad = _read_all(mlog, msgs)
    finally:
        mlog.close()
    if not msgs:
        raise BadLog(f"{path}: not a log (neither a flightstack core log nor a MAVLink .tlog: no message decoded)")
    return {"path": path, "messages": msgs, "bad": bad, "cut_off": _tlog_cut_off(path)}


def _read_all(mlog, msgs: list) -> int:
    bad = failures = 0
    while True:
        try:
            m = mlog.recv_match()
            failures = 0
        except Exception:  # a frame pymavlink cannot decode: count it, read on (unless stuck on it)
            bad += 1
            failures += 1
            if failures > 1000:
                return bad
            continue
        if m is None:
            return bad
        if m.get_type() == "BAD_DATA" or m.get_type().startswith("UNKNOWN_"):  # no CRC check for those
            bad += 1
        else:
            msgs.append(m)


def _vehicle_heartbeats(msgs):
    from pymavlink import mavutil

    gcs, invalid = mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID
    return [m for m in msgs if m.get_type() == "HEARTBEAT" and m.type != gcs and m.autopilot != invalid]


def _mode_name(custom: int) -> str:
    mode = mode_from_custom(custom)
    return PX4_NAMES[mode] if mode is not None else f"custom_mode {custom:#x}"


def tlog_summary(data: dict) -> dict:
    msgs = data["messages"]
    t0 = msgs[0]._timestamp
    counts: dict[str, int] = {}
    for m in msgs:
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    hb = _vehicle_heartbeats(msgs)
    modes: list[str] = []
    periods: list[list[float]] = []
    since = None
    for m in hb:
        name = _mode_name(m.custom_mode)
        if name not in modes:
            modes.append(name)
        armed = bool(m.base_mode & 128)  # MAV_MODE_FLAG_SAFETY_ARMED
        if armed and since is None:
            since = m._timestamp - t0
        elif not armed and since is not None:
            periods.append([since, m._timestamp - t0])
            since = None
    if since is not None:  # still armed when the log ends
        periods.append([since, msgs[-1]._timestamp - t0])
    boot = [m.time_boot_ms for m in msgs if m.get_type() in ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED")]
    texts = [{"t_s": m._timestamp - t0, "severity": int(m.severity), "text": m.text}
             for m in msgs if m.get_type() == "STATUSTEXT"]
    alt = [m.relative_alt / 1000 for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]
    return {"file": str(data["path"]), "kind": "tlog", "messages": len(msgs), "bad_frames": data["bad"],
            "duration_s": msgs[-1]._timestamp - t0, "start_unix_s": t0,
            "vehicle_time_s": [min(boot) / 1e3, max(boot) / 1e3] if boot else None,
            "vehicle_sysids": sorted({m.get_srcSystem() for m in hb}),
            "counts": dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))),
            "modes": modes, "armed_periods_s": periods, "statustexts": texts,
            "max_relative_altitude_m": max(alt) if alt else None,
            "truncated": bool(data["cut_off"]), "truncated_bytes": data["cut_off"]}


def tlog_text(s: dict) -> str:
    lines = [f"tlog {s['file']}: {s['messages']} messages over {s['duration_s']:.2f} s (wall clock)"
             + (f", {s['bad_frames']} undecodable" if s["bad_frames"] else "")
             + (f"; TRUNCATED (the last frame cut off, {s['truncated_bytes']} bytes)" if s["truncated"] else "")]
    if s["vehicle_time_s"]:
        a, b = s["vehicle_time_s"]
        lines.append(f"vehicle time (time_boot_ms) {a:.2f} … {b:.2f} s")
    lines.append("by type: " + ", ".join(f"{k} {v}" for k, v in s["counts"].items()))
    lines.append(f"vehicle sysid {', '.join(map(str, s['vehicle_sysids'])) or '—'}; modes seen "
                 f"{', '.join(s['modes']) or '—'}")
    p = s["armed_periods_s"]
    lines.append("armed: " + (", ".join(f"{a:.2f} … {b:.2f} s" for a, b in p) if p else "never"))
    if s["max_relative_altitude_m"] is not None:
        lines.append(f"max relative altitude {s['max_relative_altitude_m']:.2f} m")
    texts = s["statustexts"]
    lines.append(f"STATUSTEXT ({len(texts)}):")
    for x in texts[:40]:
        lines.append(f"  {x['t_s']:8.2f} s  [{x['severity']}] {x['text']}")
    if len(texts) > 40:
        lines.append(f"  … {len(texts) - 40} more")
    return "\n".join(lines)


def plot_tlog(data: dict, out: Path) -> None:
    plt = _pyplot()
    msgs = data["messages"]
    gp = [m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]
    lp = [m for m in msgs if m.get_type() == "LOCAL_POSITION_NED"]
    fig, ax = plt.subplots(3, 1, figsize=(11, 10))
    if gp:
        ax[0].plot([m.time_boot_ms / 1e3 for m in gp], [m.relative_alt / 1000 for m in gp], "C2", label="relative alt")
    if lp:
        tl = [m.time_boot_ms / 1e3 for m in lp]
        ax[0].plot(tl, [-m.z for m in lp], "k--", lw=0.8, label="−z (LOCAL_POSITION_NED)")
        for name, c in (("x", "C0"), ("y", "C1"), ("z", "C2")):
            ax[1].plot(tl, [getattr(m, name) for m in lp], c, label=f"{name} NED")
        ax[2].plot([m.y for m in lp], [m.x for m in lp], "C0")
        ax[2].set_aspect("equal", adjustable="datalim")
    elif gp:
        ax[2].plot([m.lon / 1e7 for m in gp], [m.lat / 1e7 for m in gp], "C0")
    ax[0].set_ylabel("altitude (m)")
    ax[0].set_title(f"{Path(data['path']).name}")
    ax[1].set_ylabel("position NED (m)")
    ax[1].set_xlabel("vehicle time (time_boot_ms, s)")
    ax[0].set_xlabel("vehicle time (time_boot_ms, s)")
    ax[2].set_xlabel("east (m)" if lp else "longitude (°)")
    ax[2].set_ylabel("north (m)" if lp else "latitude (°)")
    for a in ax:
        a.grid(True, alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    try:
        fig.savefig(out, dpi=90)
    finally:
        plt.close(fig)


# --- a ULog ----------------------------------------------------------------------------------------------

ULOG_MAGIC = b"ULog\x01\x12\x35"


def is_ulog(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            return f.read(len(ULOG_MAGIC)) == ULOG_MAGIC
    except OSError:
        return False


def read_ulog(path: Path):
    from pyulog import ULog

    try:
        with contextlib.redirect_stdout(io.StringIO()):  # pyulog prints its own notes
            return ULog(str(path))
    except Exception as e:  # pyulog raises its own ULogException, or struct/Index errors on a damaged file
        raise BadLog(f"{path}: not a readable ULog ({type(e).__name__}: {e})") from None


def ulog_summary(log) -> dict:
    start, end = log.start_timestamp, log.last_timestamp
    duration = max(end - start, 0) * 1e-6
    topics = {}
    for d in sorted(log.data_list, key=lambda d: (d.name, d.multi_id)):
        n = len(d.data["timestamp"])
        span = (int(d.data["timestamp"][-1]) - int(d.data["timestamp"][0])) * 1e-6 if n > 1 else 0.0
        topics[d.name if d.multi_id == 0 else f"{d.name}[{d.multi_id}]"] = {
            "samples": n, "rate_hz": round((n - 1) / span, 1) if span > 0 else None}
    out = {"kind": "ULog", "duration_s": duration, "start_s": start * 1e-6, "info": dict(log.msg_info_dict),
           "topics": topics, "parameters": len(log.initial_parameters),
           "parameters_changed": [(t * 1e-6, name, value) for t, name, value in log.changed_parameters],
           "messages": [(m.timestamp * 1e-6, m.log_level_str(), m.message) for m in log.logged_messages],
           "dropouts": len(log.dropouts)}
    pos = next((d.data for d in log.data_list if d.name == "vehicle_local_position"), None)
    if pos is not None and len(pos["z"]):
        out["max_altitude_m"] = _finite(-np.nanmin(pos["z"]))
    return out


def ulog_text(s: dict) -> str:
    info = s["info"]
    lines = [f"ULog: {info.get('sys_name', '?')} {info.get('ver_sw', '')}".rstrip()
             + f", {s['duration_s']:.2f} s from t = {s['start_s']:.3f} s, {s['dropouts']} dropouts",
             f"parameters {s['parameters']}, changed in flight {len(s['parameters_changed'])}"]
    if "max_altitude_m" in s:
        lines.append(f"maximum altitude {_f(s['max_altitude_m'], '.2f', ' m')}")
    lines.append("topics:")
    for name, t in s["topics"].items():
        rate = f"{t['rate_hz']:.1f} Hz" if t["rate_hz"] else "—"
        lines.append(f"  {name:32s} {t['samples']:8d} samples  {rate}")
    if s["messages"]:
        lines.append("messages:")
        lines += [f"  {t:9.3f} s  {level:8s} {text}" for t, level, text in s["messages"][:40]]
        if len(s["messages"]) > 40:
            lines.append(f"  … {len(s['messages']) - 40} more")
    return "\n".join(lines)


def plot_ulog(log, out: Path) -> None:
    plt = _pyplot()
    data = {d.name: d.data for d in log.data_list if d.multi_id == 0}
    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    pos = data.get("vehicle_local_position")
    if pos is not None:
        axes[0].plot(pos["timestamp"] * 1e-6, -pos["z"], label="altitude (−z NED)")
    axes[0].set_ylabel("m")
    axes[0].legend(loc="best")
    ctl = data.get("flightstack_controller")
    if ctl is not None:
        for axis in ("x", "y", "z"):
            axes[1].plot(ctl["timestamp"] * 1e-6, ctl[f"err_{axis}_m"], label=f"error {axis} (NWU)")
        axes[1].legend(loc="best")
    axes[1].set_ylabel("m")
    axes[1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
