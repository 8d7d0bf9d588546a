#!/usr/bin/env python3
"""Credentials for the authenticated zenoh router of docker/compose.yaml (docker/README.md, "Credentials").

    python3 docker/make_credentials.py [--vehicles N] [--out DIR] [--force]

writes into DIR (default docker/secrets, a directory only its owner may enter):
- `users`: the router's user/password dictionary (zenoh's usrpwd `dictionary_file`), one `user:password` a line;
- `<user>.json5`: each user's zenoh session config, `{transport: {auth: {usrpwd: {user, password}}}}`, the file a
  flightstack process is pointed at with FLIGHTSTACK_ZENOH_CONFIG (or a script opens with zenoh.Config.from_file).

Users: `vehicle-<sysid>` for sysid 1 … N (the router lets each publish only under flightstack/<sysid>/**),
`gcs` (the ground station) and `viewer` (a script on the host); the last two may only read. Random passwords
(secrets.token_urlsafe). Standard library only, so it runs on a host without flightstack installed.
"""

from __future__ import annotations

import argparse
import json
import secrets
import sys
from pathlib import Path

READERS = ("gcs", "viewer")


def users(vehicles: int) -> list[str]:
    return [f"vehicle-{sysid}" for sysid in range(1, vehicles + 1)] + list(READERS)


def session_config(user: str, password: str) -> str:
    return json.dumps({"transport": {"auth": {"usrpwd": {"user": user, "password": password}}}}, indent=2) + "\n"


def write(out: Path, names: list[str]) -> list[Path]:
    """The users file and one session config per user; the passwords are new every time."""
    passwords = {name: secrets.token_urlsafe(24) for name in names}  # [A-Za-z0-9_-]: no ':' and no quote
    files = {out / "users": "".join(f"{n}:{p}\n" for n, p in passwords.items())}
    files.update({out / f"{n}.json5": session_config(n, p) for n, p in passwords.items()})
    out.mkdir(parents=True, exist_ok=True)
    # The directory keeps the host's other users out. The files stay readable (0644) because compose mounts
    # each into its container as is, where the service runs as a user of its own (uid 1000 in our image).
    out.chmod(0o700)
    (out / ".gitignore").write_text("*\n")  # never committed
    for path, text in files.items():
        path.write_text(text)
        path.chmod(0o644)
    return list(files)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="make_credentials.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--vehicles", type=int, default=2, metavar="N", help="vehicle users for sysid 1 … N (default 2)")
    p.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "secrets", metavar="DIR")
    p.add_argument("--force", action="store_true", help="replace existing credentials (every password changes)")
    args = p.parse_args(argv)
    if args.vehicles < 1:
        p.error(f"--vehicles must be at least 1, got {args.vehicles}")
    names = users(args.vehicles)
    taken = [args.out / "users", *(args.out / f"{n}.json5" for n in names)]
    if not args.force and any(f.exists() for f in taken):
        p.error(f"credentials already in {args.out}; --force replaces them all (then restart every service)")
    for path in write(args.out, names):
        print(path)
    if args.vehicles > 2:
        print(f"docker/zenoh.json5 lets vehicles 1 and 2 publish; add a rule, a subject and a policy for each of "
              f"3 … {args.vehicles} (see its comments)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
