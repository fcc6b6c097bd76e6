"""The ``tcwm`` console script: one entry point, one subcommand per job."""

from __future__ import annotations

import argparse
import logging
import sys

from tcwm_gym.errors import TCWMError

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    """Build the ``tcwm`` argument parser with every subcommand registered."""
    from tcwm_gym.cli import data_cmds, demo_cmd, model_cmds

    parser = argparse.ArgumentParser(prog="tcwm", description="Task-centric world models on frozen visual embeddings.")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at DEBUG level")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in (data_cmds, model_cmds, demo_cmd):
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``tcwm``; bad input exits with status 2 and a one-line error."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args.func(args) or 0)
    except (TCWMError, ValueError, FileNotFoundError, ImportError) as exc:  # ImportError: a missing optional extra
        print(f"tcwm {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tcwm {args.command}: interrupted; re-run the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
