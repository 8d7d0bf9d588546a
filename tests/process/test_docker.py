"""docker/ checked without an engine: the compose file parses, names real services wired as docker/README.md
says (through the router, each core's link ports published as flightproto.ports has them, each zenoh session
logged in as the user the router's rules expect), and every flightstack command it runs exists and accepts its
arguments. What the router's authentication and rules do is tests/process/test_zenoh_auth.py."""

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
import zenoh

from flightproto.ports import api_port, gcs_port, sysid
from flightproto.zenoh_session import CONFIG_ENV
from flightstack.cli import build_parser

DOCKER = Path(__file__).resolve().parents[2] / "docker"
COMPOSE = yaml.safe_load((DOCKER / "compose.yaml").read_text())
SERVICES = COMPOSE["services"]
FLIGHTSTACK = {name: s for name, s in SERVICES.items() if s.get("image", "").startswith("flightstack")}


def test_the_compose_file_has_the_router_and_the_vehicle_services():
    assert {"zenoh", "sitl", "core", "gcs"} <= set(SERVICES)
    assert SERVICES["zenoh"]["image"].startswith("eclipse/zenoh")
    mounted = {v.split(":")[0] for v in SERVICES["zenoh"]["volumes"]}
    assert "./zenoh.json5" in mounted
    router = zenoh.Config.from_file(str(DOCKER / "zenoh.json5"))  # zenoh's own parser: JSON5, keys it knows
    assert json.loads(router.get_json("mode")) == "router"
    assert "tcp/0.0.0.0:7447" in json.loads(router.get_json("listen/endpoints"))
    assert SERVICES["sitl"]["build"]["dockerfile"] == "docker/Dockerfile"
    published = {p for s in SERVICES.values() for p in s.get("ports", [])}
    assert "127.0.0.1:8080:8080" in published
    assert all(p.startswith("127.0.0.1:") for p in published)  # nothing open to the LAN unless asked


def test_each_core_publishes_its_own_gcs_and_api_link_ports():
    cores = {name: s for name, s in FLIGHTSTACK.items() if str(s["command"][0]) == "core"}
    assert len(cores) >= 2  # the vehicle and the fleet profile's second one
    for name, s in cores.items():
        instance = build_parser().parse_args([str(c) for c in s["command"]]).instance
        want = {f"127.0.0.1:{p}:{p}/udp" for p in (gcs_port(instance), api_port(instance))}
        assert set(s["ports"]) == want, name


def router_rules() -> dict[str, set[str]]:
    """{username: the key expressions the router lets it publish} from docker/zenoh.json5's access control."""
    acl = json.loads(zenoh.Config.from_file(str(DOCKER / "zenoh.json5")).get_json("access_control"))
    rules = {r["id"]: r for r in acl["rules"]}
    subjects = {s["id"]: s for s in acl["subjects"]}
    out: dict[str, set[str]] = {}
    for policy in acl["policies"]:
        for rule in (rules[r] for r in policy["rules"]):
            if rule["permission"] == "allow" and "ingress" in rule["flows"] and "put" in rule["messages"]:
                for subject in (subjects[s] for s in policy["subjects"]):
                    for user in subject.get("usernames") or ["*"]:
                        out.setdefault(user, set()).update(rule["key_exprs"])
    return out


def session_user(name: str) -> str:
    """The zenoh user a service logs in as: the secret its FLIGHTSTACK_ZENOH_CONFIG names, written by
    docker/make_credentials.py as secrets/<user>.json5."""
    service = FLIGHTSTACK[name]
    secret = service["environment"][CONFIG_ENV].removeprefix("/run/secrets/")
    assert secret in service["secrets"], name  # the file it is pointed at is mounted
    path = COMPOSE["secrets"][secret]["file"]
    assert path.startswith("./secrets/") and path.endswith(".json5"), path
    return path.removeprefix("./secrets/").removesuffix(".json5")


def test_the_router_requires_a_login_and_each_session_logs_in_as_the_user_its_rules_expect():
    router = zenoh.Config.from_file(str(DOCKER / "zenoh.json5"))
    users_file = json.loads(router.get_json("transport/auth/usrpwd/dictionary_file"))
    assert users_file.startswith("/run/secrets/")
    assert users_file.removeprefix("/run/secrets/") in SERVICES["zenoh"]["secrets"]
    assert COMPOSE["secrets"][users_file.removeprefix("/run/secrets/")]["file"] == "./secrets/users"
    acl = json.loads(router.get_json("access_control"))
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    publishers = router_rules()
    assert "*" not in publishers  # nobody may publish just for having logged in
    for name, service in FLIGHTSTACK.items():
        command = [str(c) for c in service["command"]]
        if command[0] == "core":  # a vehicle publishes exactly its own keys
            vehicle = sysid(build_parser().parse_args(command).instance)
            assert session_user(name) == f"vehicle-{vehicle}", name
            assert publishers[f"vehicle-{vehicle}"] == {f"flightstack/{vehicle}/**"}, name
        elif command[0] == "gcs":  # the ground station only reads
            assert session_user(name) == "gcs" and "gcs" not in publishers
    assert (DOCKER / "make_credentials.py").is_file() and "/secrets/" in (DOCKER / ".gitignore").read_text()


@pytest.mark.parametrize("name", sorted(FLIGHTSTACK))
def test_every_service_runs_a_real_flightstack_command_through_the_router(name):
    command = [str(c) for c in FLIGHTSTACK[name]["command"]]
    args = build_parser().parse_args(command)  # argparse exits (SystemExit) on anything it does not know
    assert args.handler is not None
    if command[0] in ("core", "gcs"):  # they meet only through the router
        assert args.zenoh_mode == "client" and args.zenoh_connect == ["tcp/zenoh:7447"]
    if command[0] == "core":
        assert args.sim_host in SERVICES and args.mavlink_host == "0.0.0.0"
    if command[0] == "gcs":
        hosts = [h.rpartition("=")[2] for h in args.mavlink_host]
        assert set(hosts) <= set(SERVICES) and args.host == "0.0.0.0"
    for dep in FLIGHTSTACK[name].get("depends_on", []):
        assert dep in SERVICES


@pytest.mark.parametrize("sub", sorted({str(s["command"][0]) for s in FLIGHTSTACK.values()}))
def test_each_subcommand_the_compose_file_uses_exists(sub):
    r = subprocess.run([sys.executable, "-m", "flightstack.cli", sub, "--help"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    assert "usage: flightstack " + sub in r.stdout


def test_the_dockerfile_installs_every_package_as_a_non_root_user():
    text = (DOCKER / "Dockerfile").read_text()
    assert re.search(r"^FROM python:3\.11-slim", text, re.M)
    pyproject = (DOCKER.parent / "pyproject.toml").read_text()
    packages = re.search(r"include = \[(.*?)\]", pyproject).group(1)
    for pkg in re.findall(r'"(\w+)\*"', packages):
        assert re.search(rf"^COPY {pkg} \./{pkg}$", text, re.M), pkg
    assert "pip install ." in text
    user = re.findall(r"^USER (\S+)", text, re.M)
    assert user and user[-1] != "root"
    assert re.search(r'^ENTRYPOINT \["flightstack"\]', text, re.M)


def dockerfile_instructions() -> dict[str, list[str]]:
    """{INSTRUCTION: [its arguments, one entry per occurrence]}, continuation lines joined, comments dropped."""
    out: dict[str, list[str]] = {}
    text = re.sub(r"\\\n\s*", " ", (DOCKER / "Dockerfile").read_text())
    for line in text.splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            word, _, rest = line.strip().partition(" ")
            out.setdefault(word.upper(), []).append(rest.strip())
    return out


def healthcheck_command() -> list[str]:
    """The HEALTHCHECK's exec-form command, the script's path in the image replaced by its source here."""
    (check,) = dockerfile_instructions()["HEALTHCHECK"]
    options, _, command = check.partition("CMD ")
    assert re.fullmatch(r"(--(interval|timeout|start-period|retries)=\w+ ?)+", options.strip()), options
    argv = json.loads(command)  # the exec form: no shell needed in the image
    copies = {dst: src for src, dst in (c.split() for c in dockerfile_instructions()["COPY"] if len(c.split()) == 2)}
    script = next(a for a in argv if a.endswith(".py"))
    assert script in copies, f"the HEALTHCHECK runs {script}, which no COPY puts there"
    assert (DOCKER.parent / copies[script]).is_file()
    return [sys.executable if a == "python" else str(DOCKER.parent / copies[script]) if a == script else a
            for a in argv]


def test_the_images_entrypoint_and_command_are_a_real_flightstack_command():
    found = dockerfile_instructions()
    entrypoint, cmd = json.loads(found["ENTRYPOINT"][-1]), json.loads(found["CMD"][-1])
    assert entrypoint == ["flightstack"]
    args = build_parser().parse_args(cmd)  # `docker run IMAGE` with no command: `flightstack up`
    assert cmd == ["up"] and args.handler.__module__ == "flightstack.launcher"
    assert "flightstack = \"flightstack.cli:main\"" in (DOCKER.parent / "pyproject.toml").read_text()
    assert not re.search(r"\b(gcc|g\+\+|build-essential|apt-get)\b", (DOCKER / "Dockerfile").read_text())


def test_the_healthcheck_fails_quickly_where_no_vehicle_answers():
    from sim_instances import free_instance

    instance = free_instance()
    start = time.monotonic()
    r = subprocess.run(healthcheck_command() + ["--within", "1"], capture_output=True, text=True, timeout=30,
                       env={**os.environ, "PX4_INSTANCE": str(instance)})
    took = time.monotonic() - start
    assert r.returncode == 1, r.stdout + r.stderr
    assert f"no HEARTBEAT from sysid {sysid(instance)}" in r.stderr and took < 5, (took, r.stderr)


def test_the_healthcheck_refuses_a_bad_instance():
    r = subprocess.run(healthcheck_command(), capture_output=True, text=True, timeout=30,
                       env={**os.environ, "PX4_INSTANCE": "abc"})
    assert r.returncode == 2 and "PX4_INSTANCE='abc'" in r.stderr, r.stderr
