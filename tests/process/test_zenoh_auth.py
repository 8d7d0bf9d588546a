"""The authenticated zenoh deployment of docker/, without docker: the shipped router config (docker/zenoh.json5)
opened as a router in this process, with users from the shipped docker/make_credentials.py, and sessions opened
as the processes open theirs (flightproto.zenoh_session.open_session with a user's config file).

zenoh's user/password authentication and its access control are in zenoh's core, not in plugins: the Python
package's router applies them exactly as zenohd does. Only what a loopback test must change is changed: the
listening port (7447 may be a vehicle's own, docs/telemetry.md "Sessions") and the users file's path (a compose
secret in the container); the admin space is on, as zenohd always runs it.

- the vehicle, logged in as itself, publishes every one of its keys and answers `latest`; every logged-in user
  reads them;
- another user (the other vehicle, the ground station, a viewer) publishing or answering under the vehicle's
  keys reaches nobody, and the same forgery with the access rules off does (so the check can fail);
- no credentials, an unknown user or a wrong password: no session; a core given wrong credentials says so and
  exits 2 instead of waiting for ever;
- the router's admin space is closed to users.
"""

import json
import os
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh
from cli_process import START_S
from netutil import free_tcp_port

from flightproto import telemetry as schema
from flightproto.zenoh_session import CLIENT_OPEN_TIMEOUT_S, CONFIG_ENV, close_session, open_session

DOCKER = Path(__file__).resolve().parents[2] / "docker"
VEHICLE, OTHER = 1, 2  # the sysids the shipped rules know
TOPICS = ("state", "setpoint", "control", "control/batch", "status", "mission", "events")
WAIT_S = 10.0


def make_credentials(*argv) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(DOCKER / "make_credentials.py"), *map(str, argv)],
                          capture_output=True, text=True, timeout=60)


@pytest.fixture(scope="module")
def secrets(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("zenoh") / "secrets"
    r = make_credentials("--out", out)
    assert r.returncode == 0, r.stderr
    return out


def router_config(secrets: Path, port: int, access_control: bool = True):
    config = zenoh.Config.from_file(str(DOCKER / "zenoh.json5"))
    config.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    shipped = json.loads(config.get_json("transport/auth/usrpwd/dictionary_file"))
    assert shipped, "docker/zenoh.json5 names no users file: its router would take anyone"
    config.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(secrets / "users")))
    config.insert_json5("adminspace/enabled", "true")  # zenohd turns it on whatever its config says
    if not access_control:
        config.insert_json5("access_control/enabled", "false")
    return config


class Router:
    def __init__(self, secrets: Path, access_control: bool = True):
        port = free_tcp_port()
        self.endpoint = f"tcp/127.0.0.1:{port}"
        self.session = zenoh.open(router_config(secrets, port, access_control))
        self.secrets = secrets
        self.sessions = []

    def login(self, user: str):
        """A client session of the router as `user`, opened as flightstack's processes open theirs."""
        s = open_session([self.endpoint], mode="client", config_file=self.secrets / f"{user}.json5")
        self.sessions.append(s)
        return s

    def close(self):
        for s in self.sessions:
            close_session(s)
        close_session(self.session)


@pytest.fixture(scope="module")
def router(secrets):
    r = Router(secrets)
    yield r
    r.close()


def wait_for(predicate, what: str, poke=lambda: None):
    """Until predicate() holds, calling poke() meanwhile (a put repeated until the subscription has
    reached the publisher's side)."""
    deadline = time.monotonic() + WAIT_S
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        poke()
        time.sleep(0.02)


def replies(session, key: str) -> list[tuple[str, str]]:
    """Every answer from every queryable (none kept back by zenoh's consolidation, which keeps one per key)."""
    answers = session.get(key, timeout=2.0, target=zenoh.QueryTarget.ALL, consolidation=zenoh.ConsolidationMode.NONE)
    return [(str(r.ok.key_expr), r.ok.payload.to_string()) for r in answers if r.ok]


def received(session, key: str = f"{schema.PREFIX}/**") -> list[tuple[str, str]]:
    got: list[tuple[str, str]] = []
    session.declare_subscriber(key, lambda s: got.append((str(s.key_expr), s.payload.to_string())))
    return got  # a subscriber with a callback lives as long as its session


def test_the_vehicle_publishes_its_keys_and_every_logged_in_user_reads_them(router):
    vehicle = router.login(f"vehicle-{VEHICLE}")
    vehicle.declare_queryable(schema.key(VEHICLE, "latest"),
                              lambda q: q.reply(schema.key(VEHICLE, "latest"), "latest of 1"))
    readers = {user: router.login(user) for user in ("gcs", "viewer")}
    keys = {schema.key(VEHICLE, t) for t in TOPICS}
    for user, reader in readers.items():
        got = received(reader)
        wait_for(lambda got=got: keys <= {k for k, _ in got}, f"{user} to receive every key of vehicle {VEHICLE}",
                 poke=lambda: [vehicle.put(k, "genuine") for k in sorted(keys)])
        assert (schema.key(VEHICLE, "latest"), "latest of 1") in replies(reader, schema.key(VEHICLE, "latest"))


def forge(router: Router, forger_user: str) -> tuple[list, list]:
    """`forger_user` publishes and answers `latest` under vehicle 1's keys; what a separate viewer got of it.

    No fixed wait decides that nothing came: the router takes a session's messages in order, so once the
    forger's own query after its forgery is answered, the router has dealt with the forgery; the vehicle's
    marker published after that reaches the viewer behind anything the router let through."""
    vehicle = router.login(f"vehicle-{VEHICLE}")
    vehicle.declare_queryable(schema.key(VEHICLE, "latest"), lambda q: q.reply(schema.key(VEHICLE, "latest"),
                                                                               "genuine"))
    viewer = router.login("viewer")
    got = received(viewer)
    wait_for(lambda: ("genuine",) in {(p,) for _, p in got}, "the vehicle's own record",
             poke=lambda: vehicle.put(schema.key(VEHICLE, "state"), "genuine"))
    forger = router.login(forger_user)
    forger.declare_queryable(schema.key(VEHICLE, "latest"), lambda q: q.reply(schema.key(VEHICLE, "latest"),
                                                                              "forged"))
    for t in TOPICS:
        forger.put(schema.key(VEHICLE, t), "forged")
    # Its own query comes after its forgery: answered, the router has dealt with what the forger sent before.
    assert ("genuine" in {p for _, p in replies(forger, schema.key(VEHICLE, "latest"))})
    vehicle.put(schema.key(VEHICLE, "events"), "marker")
    wait_for(lambda: ("marker" in {p for _, p in got}), "the vehicle's marker")
    answers = replies(viewer, schema.key(VEHICLE, "latest"))
    return [s for s in got if s[1] == "forged"], [a for a in answers if a[1] == "forged"]


@pytest.mark.parametrize("forger", [f"vehicle-{OTHER}", "gcs", "viewer"])
def test_another_user_publishing_or_answering_under_the_vehicle_keys_reaches_nobody(router, forger):
    samples, answers = forge(router, forger)
    assert samples == [] and answers == []


def test_without_the_access_rules_the_same_forgery_would_reach_the_viewer(secrets):
    """The check above can fail: the same router config with access_control off delivers the forgery."""
    open_router = Router(secrets, access_control=False)
    try:
        samples, answers = forge(open_router, "viewer")
    finally:
        open_router.close()
    assert {k for k, _ in samples} == {schema.key(VEHICLE, t) for t in TOPICS}
    assert answers == [(schema.key(VEHICLE, "latest"), "forged")]


def client_config(usrpwd: dict | None):
    """A bare zenoh client that tries once (zenoh's own client default): a refusal is seen at once."""
    config = {"mode": "client", "connect": {"endpoints": [], "timeout_ms": 0},
              "scouting": {"multicast": {"enabled": False}}}
    if usrpwd is not None:
        config["transport"] = {"auth": {"usrpwd": usrpwd}}
    return config


def test_no_credentials_an_unknown_user_or_a_wrong_password_get_no_session(router, secrets):
    good = json.loads((secrets / "viewer.json5").read_text())["transport"]["auth"]["usrpwd"]
    cases = {"no credentials": None, "an unknown user": {"user": "intruder", "password": good["password"]},
             "a wrong password": {"user": "viewer", "password": good["password"] + "x"},
             "the right one": good}
    opened = {}
    for case, usrpwd in cases.items():
        config = client_config(usrpwd)
        config["connect"]["endpoints"] = [router.endpoint]
        try:
            zenoh.open(zenoh.Config.from_json5(json.dumps(config))).close()
            opened[case] = True
        except zenoh.ZError:
            opened[case] = False
    assert opened == {"no credentials": False, "an unknown user": False, "a wrong password": False,
                      "the right one": True}


@pytest.mark.parametrize("given_by", ["environment", "--zenoh-config"])
def test_a_core_with_wrong_credentials_says_so_and_exits_2(router, secrets, tmp_path, given_by):
    wrong = tmp_path / "vehicle.json5"
    usrpwd = {"user": f"vehicle-{VEHICLE}", "password": "not-the-password"}
    wrong.write_text(json.dumps({"transport": {"auth": {"usrpwd": usrpwd}}}))
    env = {k: v for k, v in os.environ.items() if k != CONFIG_ENV}
    if given_by == "environment":
        env[CONFIG_ENV], option = str(wrong), []
    else:
        option = ["--zenoh-config", str(wrong)]
    r = subprocess.run([sys.executable, "-m", "flightstack.cli", "core", "--instance", "0", "--no-mavlink",
                        "--zenoh-mode", "client", "--zenoh-connect", router.endpoint, *option],
                       env=env, capture_output=True, text=True, timeout=START_S)
    assert r.returncode == 2, r.stderr  # and not a core waiting for ever (the timeout above)
    assert "cannot open the zenoh session" in r.stderr and f"check the credentials in {wrong}" in r.stderr, r.stderr
    assert f"within {CLIENT_OPEN_TIMEOUT_S:g} s" in r.stderr


def test_the_router_admin_space_is_closed_to_users(router):
    viewer = router.login("viewer")
    router_zid = str(router.session.info.zid())
    assert replies(router.session, f"@/{router_zid}/router")  # it is there (the router's own session sees it)
    assert replies(viewer, f"@/{router_zid}/**") == []


def test_the_credentials_script_keeps_them_private_and_never_overwrites_them(secrets):
    users = dict(line.split(":", 1) for line in (secrets / "users").read_text().splitlines())
    assert set(users) == {f"vehicle-{VEHICLE}", f"vehicle-{OTHER}", "gcs", "viewer"}
    assert len(set(users.values())) == len(users) and all(len(p) >= 32 for p in users.values())
    for user, password in users.items():
        assert json.loads((secrets / f"{user}.json5").read_text()) == {
            "transport": {"auth": {"usrpwd": {"user": user, "password": password}}}}
    assert stat.S_IMODE(secrets.stat().st_mode) == 0o700  # the host's other users cannot enter it
    assert (secrets / ".gitignore").read_text() == "*\n"
    before = (secrets / "users").read_text()
    r = make_credentials("--out", secrets)
    assert r.returncode == 2 and "--force" in r.stderr and (secrets / "users").read_text() == before
