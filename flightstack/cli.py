"""The `flightstack` command line: one entry point, a subcommand per job."""

from __future__ import annotations

import argparse
import sys

from flightstack import __version__


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="flightstack", description=__doc__)
    parser.add_argument("--version", action="version", version=f"flightstack {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    from flightstack import launcher, processes
    from flightstack.experiment import command as experiment_command

    launcher.add_parser(sub)
    processes.add_parsers(sub)
    __import__("flightstack.logview").logview.add_parser(sub)  # `flightstack log`
    experiment_command.add_parsers(sub)
    __import__("flightstack.fly").fly.add_parser(sub)  # `flightstack fly FILE`
    __import__("flightstack.ground").ground.add_parser(sub)  # `flightstack gcs`
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
