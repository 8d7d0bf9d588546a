"""The vehicle's telemetry over zenoh (schema: flightproto.telemetry), published off the tick.

The loop calls `tick` after every tick has been answered: it only appends the tick's own record
(flightcore.tick.TickRecord, immutable, so it may cross threads as it is), and every BATCH_TICKS ticks hands
a batch to a bounded queue; records (state, setpoint, control at ≤ 50 Hz, status at 5 Hz — on the wall clock,
so a fast simulation does not flood readers) are handed over as raw tuples too. A thread of its own drains the
queue: it builds the JSON and the binary batches and puts them on zenoh. When the queue is full the oldest item
is dropped and counted (`dropped`), so a stalled network never grows the core's memory or slows its tick.

A queryable on `flightstack/<sysid>/latest` answers with the latest records, so a late viewer is complete at once.
"""

from __future__ import annotations

import math
import sys
import threading
import time

from flightcore.io.outbox import QueuedPublisher
from flightmath.frames import euler_to_quat, nwu_to_ned, wrap_pi
from flightmath.geo import Home, ned_to_geodetic
from flightproto import telemetry as schema
from flightproto.zenoh_session import close_session

BATCH_TICKS = 50  # 1 kHz samples per binary batch (20 batches a second at real time)
RECORD_PERIOD_S = 0.02  # state, setpoint and control at most 50 Hz (wall clock)
STATUS_PERIOD_S = 0.2
MISSION_PERIOD_S = 1.0
QUEUE_MAX = 256
_NAN4 = (math.nan,) * 4


class TelemetryPublisher(QueuedPublisher):
    def __init__(self, session, sysid: int, describe=None, queue_max: int = QUEUE_MAX):
        """`session`: an open zenoh session (closed by `close`); `describe()` → the status fields that only
        the loop and the MAVLink face know (battery, links, tick rate …), called at the status rate."""
        self.session, self.sysid = session, sysid
        self.describe = describe or (lambda: {})
        self.published = 0
        self._batch_t: list[int] = []
        self._batch_v: list[tuple] = []
        now = time.perf_counter()
        self._next_record = self._next_status = now
        self._next_mission = now
        self._mission_seen: tuple | None = None
        self.latest: dict[str, dict] = {}
        self._latest_lock = threading.Lock()
        enc_json = _encoding(schema.JSON_ENCODING, schema.JSON_SCHEMA)
        self._enc_json = enc_json
        # express: each record goes out at once, not held for a batch (latency over throughput)
        self._pubs = {topic: session.declare_publisher(schema.key(sysid, topic), encoding=enc_json, express=True)
                      for topic in ("state", "setpoint", "control", "status", "mission", "events")}
        self._pubs["control/batch"] = session.declare_publisher(
            schema.key(sysid, "control/batch"), encoding=_encoding(schema.BATCH_ENCODING, schema.BATCH_SCHEMA))
        self._queryable = session.declare_queryable(schema.key(sysid, "latest"), self._answer)
        # A thread holding the GIL could keep the tick waiting for up to the switch interval (5 ms by
        # default); at 100 µs the tick gets it back within a tenth of its period.
        sys.setswitchinterval(1e-4)
        self._start_outbox("telemetry", queue_max)

    # --- the loop's side (between ticks; cheap) --------------------------------------------------------

    def tick(self, rec, core) -> None:
        """After a tick: its record (flightcore.tick.TickRecord) into the batch, and the records and the status
        at their rates. `core` is asked only for what no tick records: the commander's status and mission."""
        self._batch_t.append(rec.t_us)
        self._batch_v.append(rec)
        if len(self._batch_t) >= BATCH_TICKS:
            self._push(("batch", self._batch_t, self._batch_v))
            self._batch_t, self._batch_v = [], []
        now = time.perf_counter()
        if now < self._next_record:
            return
        self._next_record = now + RECORD_PERIOD_S
        t_us = rec.t_us
        self._push(("records", time.time(), rec))
        if now >= self._next_status:
            self._next_status = now + STATUS_PERIOD_S
            commander = core.commander
            status = {"mode": commander.status.mode, "armed": rec.armed, "landed": commander.status.landed,
                      "controller": core.controller_name, "nonfinite": core.nonfinite}
            status.update(self.describe())
            self._push(("status", t_us, time.time(), status))
            ex = commander.mission
            seen = (ex.items, ex.current, ex.complete, ex.started, commander.status.mode)
            if seen != self._mission_seen or now >= self._next_mission:
                self._mission_seen, self._next_mission = seen, now + MISSION_PERIOD_S
                self._push(("mission", t_us, time.time(), ex.items, ex.current,
                            ex.mission_state(commander.status.mode.name == "AUTO_MISSION")))

    def event(self, t_us: int, text: str, severity: int = 6) -> None:
        self._push(("event", t_us, time.time(), text, severity))

    def close(self) -> bool:
        """Stop the thread and close the session, in about a second at most (the core's whole stop has
        flightproto.process.EXIT_DEADLINE_S); False if the session would not close in time (see
        flightproto.zenoh_session.close_session). What is still queued is dropped: a stop does not wait for it."""
        self._stop_outbox()
        try:
            self._queryable.undeclare()
            for p in self._pubs.values():
                p.undeclare()
        except Exception:  # undeclaring on a session whose peers are gone must not stop the shutdown
            pass
        return close_session(self.session)

    # --- the thread -----------------------------------------------------------------------------------

    def _publish(self, item) -> None:
        kind = item[0]
        if kind == "batch":
            t_list, rows = item[1], item[2]
            self._put("control/batch", schema.encode_batch(t_list, [_batch_row(r) for r in rows]))
            return
        if kind == "records":
            for topic, record in _records(self.sysid, item[1], item[2]).items():
                self._put_json(topic, record)
            return
        t_us, wall = item[1], item[2]
        base = {"v": schema.VERSION, "sysid": self.sysid, "t": t_us * 1e-6, "wall": wall}
        if kind == "status":
            status = dict(item[3])
            status["mode"] = _mode_name(status["mode"])
            status["telemetry_dropped"] = self.dropped
            self._put_json("status", {**base, **status})
        elif kind == "mission":
            items, current, state = item[3], item[4], item[5]
            self._put_json("mission", {**base, "total": len(items), "current": current, "state": state,
                                       "items": [_item_record(i, it) for i, it in enumerate(items)]})
        elif kind == "event":
            self._put_json("events", {**base, "text": item[3], "severity": item[4]})

    def _put_json(self, topic: str, record: dict) -> None:
        self._put(topic, schema.encode_json(record))
        if topic != "events":
            with self._latest_lock:
                self.latest[topic] = record

    def _put(self, topic: str, payload: bytes) -> None:
        self._pubs[topic].put(payload)
        self.published += 1

    def _answer(self, query) -> None:
        with self._latest_lock:
            latest = dict(self.latest)
        query.reply(schema.key(self.sysid, "latest"),
                    schema.encode_json({"v": schema.VERSION, "sysid": self.sysid, **latest}),
                    encoding=self._enc_json)


def vehicle_status(commander, origin: Home) -> dict:
    """The status record's battery, home and local origin: the vehicle's own, links or not (`--no-mavlink`)."""
    b = commander.battery
    home = ned_to_geodetic(origin, *nwu_to_ned(commander.home))
    return {"battery": {"percent": b.percent, "voltage": round(b.voltage_v, 3), "remaining": b.remaining},
            "home": list(home), "origin": [origin.lat_deg, origin.lon_deg, origin.alt_m]}


def _encoding(name: str, schema_name: str):
    import zenoh

    base = zenoh.Encoding.APPLICATION_JSON if name == schema.JSON_ENCODING else zenoh.Encoding.APPLICATION_OCTET_STREAM
    return base.with_schema(schema_name)


def _mode_name(mode) -> str:
    from flightproto.modes import PX4_NAMES

    return PX4_NAMES.get(mode, str(mode))


def _errors(m, ref) -> tuple:
    """Tracking errors (x, y, z [m], ψ [rad]) of a measured state against a reference; NaN without one."""
    if ref is None:
        return _NAN4
    return (m.x_m - ref.x_m, m.y_m - ref.y_m, m.z_m - ref.z_m, wrap_pi(m.yaw_rad - ref.yaw_rad))


def _batch_row(rec) -> tuple:
    return (*rec.wrench, *rec.commands, *(rec.sigma or _NAN4), *_errors(rec.measured, rec.reference))


def _records(sysid, wall, rec) -> dict:
    m, ref = rec.measured, rec.reference
    base = {"v": schema.VERSION, "sysid": sysid, "t": rec.t_us * 1e-6, "wall": wall}
    state = {**base, "pos": [m.x_m, m.y_m, m.z_m], "vel": [m.vx_nwu_mps, m.vy_nwu_mps, m.vz_nwu_mps],
             "att": [m.roll_rad, m.pitch_rad, m.yaw_rad], "rates": [m.p_radps, m.q_radps, m.r_radps],
             "quat": list(euler_to_quat(m.roll_rad, m.pitch_rad, m.yaw_rad)),
             "speed": math.hypot(m.vx_nwu_mps, m.vy_nwu_mps, m.vz_nwu_mps)}
    if ref is None:
        setpoint = {**base, "active": False}
    else:
        att_sp = rec.attitude_sp
        setpoint = {**base, "active": True, "pos": [ref.x_m, ref.y_m, ref.z_m],
                    "vel": [ref.vx_mps, ref.vy_mps, ref.vz_mps], "acc": [ref.ax_mps2, ref.ay_mps2, ref.az_mps2],
                    "yaw": ref.yaw_rad, "att_sp": [att_sp[0], att_sp[1], ref.yaw_rad] if att_sp else None,
                    "error": list(_errors(m, ref))}
    sigma = rec.sigma
    control = {**base, "wrench": list(rec.wrench), "rotors": list(rec.rotor_speeds_radps),
               "rotor_commands": list(rec.commands), "sigma": list(sigma) if sigma else None,
               "saturated": bool(rec.saturated), "armed": rec.armed}
    return {"state": state, "setpoint": setpoint, "control": control}


def _item_record(seq: int, it) -> dict:
    pos = None
    if it.xy is not None:
        pos = [it.xy[0], it.xy[1], it.z]
    return {"seq": seq, "kind": it.kind, "pos": pos, "z": it.z, "hold_s": it.hold_s, "speed": it.speed_mps}
