"""``edge-bench``: ``synth`` (render scenes), ``run`` (a suite of methods), ``ate`` (one number).

Each subcommand lives in its own module and exposes ``register(subparsers)``, which adds its
parser and sets ``func`` to a callable ``(args) -> int``.
"""

from __future__ import annotations

import argparse
import sys

from edge.cli_util import run_with_error_boundary, setup_logging


def build_parser() -> argparse.ArgumentParser:
    from bench import ate_cmd, blackout, suite
    from bench.scenes import synth_cmd

    parser = argparse.ArgumentParser(
        prog="edge-bench",
        description="Synthetic Consensus-Inversion scenes, the paper's metrics, a suite runner.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    synth_cmd.register(sub)
    suite.register(sub)
    ate_cmd.register(sub)
    blackout.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(args.verbose)
    return run_with_error_boundary(lambda: int(args.func(args)), "edge-bench")


if __name__ == "__main__":
    sys.exit(main())
