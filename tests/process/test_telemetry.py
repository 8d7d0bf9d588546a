"""Telemetry over zenoh: the schema, the publisher's bounded queue, and a real vehicle's records read by a
real zenoh client on the documented endpoint (client mode, multicast scouting off)."""

import math
import threading

import numpy as np
import pytest
from netutil import free_tcp_port, zenoh_client
from sim_instances import free_instance, wait_for

from flightcore.io.telemetry import TelemetryPublisher
from flightmath.airframe import Airframe
from flightproto import telemetry as schema
from flightproto.zenoh_session import open_session

TIMEOUT_S = 30.0
WATCH_S = 3.0
RECORDS = ("state", "setpoint", "control")
RECORD_HZ = 50  # their documented rate, at most (docs/telemetry.md)


def test_json_records_round_trip_and_non_finite_values_become_null():
    record = {"v": schema.VERSION, "sysid": 3, "t": 1.5, "pos": [1.0, math.nan, math.inf], "ok": True}
    back = schema.decode_json(schema.encode_json(record))
    assert back == {"v": 1, "sysid": 3, "t": 1.5, "pos": [1.0, None, None], "ok": True}


@pytest.mark.parametrize("payload, words", [
    (b"{not json", "not JSON"), (b"[1, 2]", "object"), (b'{"v": 2, "t": 0}', "version 2"),
    (b'{"t": 0}', "version None"), (b"\xff\xfe", "not JSON"),
])
def test_malformed_or_foreign_records_are_refused(payload, words):
    with pytest.raises(schema.SchemaError, match=words):
        schema.decode_json(payload)


def test_batches_round_trip_at_full_resolution():
    t = np.arange(50) * 1000 + 123_000
    v = np.random.default_rng(1).normal(size=(50, len(schema.BATCH_FIELDS)))
    t2, v2 = schema.decode_batch(schema.encode_batch(t, v))
    assert (t2 == t).all() and np.allclose(v2, v.astype(np.float32))
    data = schema.encode_batch(t, v)
    for bad, words in ((data[:10], "shorter"), (b"XXXX" + data[4:], "not a control batch"),
                       (data[:-4], "header says"), (data[:4] + bytes([9]) + data[5:], "version 9")):
        with pytest.raises(schema.SchemaError, match=words):
            schema.decode_batch(bad)
    assert schema.parse_key("flightstack/7/control/batch") == (7, "control/batch")
    with pytest.raises(schema.SchemaError):
        schema.parse_key("other/7/state")


def test_a_full_queue_drops_the_oldest_and_counts_them():
    session = open_session(default=False)
    gate = threading.Event()
    pub = TelemetryPublisher(session, 99, queue_max=4)
    taken = threading.Event()
    published = []

    def publish(item):  # the network stalls: each item is held at the gate until the test opens it
        taken.set()
        gate.wait()
        published.append(item)

    pub._publish = publish
    pub._push(("event", 0, 0.0, "first", 6))
    assert taken.wait(5.0), "the publisher thread never took the first item"
    assert not pub.queue  # it holds "first" at the gate: the queue is empty again
    for i in range(10):
        pub._push(("event", i, 0.0, f"e{i}", 6))
    assert pub.dropped == 6 and [item[3] for item in pub.queue] == ["e6", "e7", "e8", "e9"]
    gate.set()
    wait_for(lambda: len(published) == 5, 5.0, "the publisher to drain its queue")
    assert [item[3] for item in published] == ["first", "e6", "e7", "e8", "e9"] and not pub.queue
    pub.close()


def test_a_zenoh_client_on_the_default_endpoint_gets_the_vehicles_telemetry(spawn, tmp_path):
    instance = free_instance()
    sysid = 1 + instance
    # Besides the default endpoint, an endpoint of its own: the continuity of the 1 kHz batches is checked there.
    # The default endpoint is held by whichever vehicle took it first, under xdist perhaps another worker's, whose
    # exit makes its clients reconnect (a gap of about a second that is not the publisher's).
    own_endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    proc = spawn(["up", "--no-gcs", "--speed", "1", "--instance", instance, "--hover", "2",
                  "--params", tmp_path / "p.json", "--zenoh-listen", own_endpoint,
                  "--log-dir", tmp_path / "logs"])
    proc.wait_line("telemetry on zenoh")
    session = zenoh_client(TIMEOUT_S)
    direct = open_session(connect=[own_endpoint], mode="client", default=False)
    got: dict[str, list] = {}
    batches_direct: list[bytes] = []
    encodings = {}
    lock = threading.Lock()

    def on_sample(sample):
        _, topic = schema.parse_key(sample.key_expr)
        with lock:
            got.setdefault(topic, []).append(sample.payload.to_bytes())
            encodings[topic] = str(sample.encoding)

    def on_direct_batch(sample):
        with lock:
            batches_direct.append(sample.payload.to_bytes())

    def records(topic: str) -> list[dict]:
        with lock:
            payloads = list(got.get(topic, []))
        return [schema.decode_json(p) for p in payloads]

    def hovering() -> bool:
        states = records("state")[-1:]
        return bool(states) and states[0]["pos"][2] > 1.8

    # Once it hovers, watch WATCH_S of the vehicle's own wall clock. The record rates are of the wall clock by design
    # (flightcore/io/telemetry.py: a fast simulation must not flood readers), so they are
    # measured on the `wall` stamps the records carry, not on when this process happens to receive them.
    def watched() -> bool:
        spans = [r[-1]["wall"] - r[0]["wall"] if (r := records(topic)) else 0.0 for topic in RECORDS]
        with lock:
            batches = list(batches_direct)
            has_status = "status" in got
        samples = sum(len(schema.decode_batch(p)[0]) for p in batches)
        return min(spans) >= WATCH_S and samples >= 2500 and has_status

    def wait(done, what: str) -> None:
        try:
            wait_for(done, TIMEOUT_S, what, poll_s=0.1)
        except AssertionError as e:
            raise AssertionError(f"{e}\n{proc.text()}") from None

    sub = session.declare_subscriber(schema.key(sysid, "**"), on_sample)
    direct_sub = direct.declare_subscriber(schema.key(sysid, "control/batch"), on_direct_batch)
    wait(hovering, "the vehicle hovering at 2 m")
    with lock:
        got.clear()
        batches_direct.clear()
    wait(watched, f"{WATCH_S:g} s of records and 2500 control samples")
    sub.undeclare()
    direct_sub.undeclare()
    with lock:
        got = {k: list(v) for k, v in got.items()}
        got["control/batch"] = list(batches_direct)
    got.update({topic: [schema.decode_json(p) for p in got[topic]] for topic in (*RECORDS, "status")})
    # Records at 50 Hz (of the wall clock), JSON with the schema named in the encoding.
    for topic in RECORDS:
        walls = [r["wall"] for r in got[topic]]
        n = sum(walls[0] <= w < walls[0] + WATCH_S for w in walls)
        # At most 50 Hz, exactly; at least 20 Hz: the publisher's thread shares two CPUs with the simulator, the
        # core and the other tests, so its rate under load is the host's (97 in 3 s seen in a parallel run).
        assert WATCH_S * 20 <= n <= WATCH_S * RECORD_HZ + 2, (topic, n)
        assert encodings[topic] == f"application/json;{schema.JSON_SCHEMA}"
    state = got["state"][-1]
    assert state["sysid"] == sysid and abs(state["pos"][2] - 2.0) < 0.1 and len(state["quat"]) == 4
    sp = got["setpoint"][-1]
    assert sp["active"] and sp["pos"][2] == pytest.approx(2.0, abs=1e-6) and abs(sp["error"][2]) < 0.1
    status = got["status"][-1]
    assert status["mode"] == "AUTO.LOITER" and status["armed"] and not status["landed"]
    # The loop's own figures, not a speed check (the host decides the speed): ticks at about the
    # simulator's pace, and a real-time factor that matches the tick rate.
    assert status["battery"]["percent"] <= 100 and 100 < status["tick_rate_hz"] < 1500
    assert status["rtf"] == pytest.approx(status["tick_rate_hz"] / 1000, rel=0.25)
    assert status["telemetry_dropped"] == 0
    # Every 1 kHz sample, in batches: consecutive ticks with no gap, σ and the wrench in them.
    assert encodings["control/batch"] == f"{schema.BATCH_ENCODING};{schema.BATCH_SCHEMA}"
    ts, rows = zip(*(schema.decode_batch(p) for p in got["control/batch"]), strict=True)
    t = np.concatenate(ts)
    gaps = [(int(a), int(b)) for a, b in zip(t[:-1], t[1:], strict=True) if b - a != 1000]
    assert len(t) >= 2500 and not gaps, gaps
    values = np.concatenate(rows)
    thrust = values[:, schema.BATCH_FIELDS.index("thrust")]
    hover = Airframe().mass_kg * Airframe().gravity_mps2
    assert np.isfinite(values[:, schema.BATCH_FIELDS.index("sigma_z")]).all()
    assert thrust.mean() == pytest.approx(hover, rel=0.05)  # it hovers: thrust carries the weight
    # The queryable: a late viewer gets the whole picture at once.
    replies = [r.ok for r in session.get(schema.key(sysid, "latest"), timeout=5.0) if r.ok is not None]
    assert replies, "no reply from the queryable"
    latest = schema.decode_json(replies[0].payload.to_bytes())
    assert {"state", "setpoint", "control", "status", "mission"} <= set(latest)
    assert latest["mission"]["total"] == 0 and latest["mission"]["state"] == 1  # MISSION_STATE_NO_MISSION
    session.close()
    direct.close()
