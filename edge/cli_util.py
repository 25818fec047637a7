"""What every command-line tool of the project shares: logging setup and the error boundary."""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable

from edge.errors import EdgeError


def setup_logging(verbose: bool = False) -> None:
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )


def run_with_error_boundary(func: Callable[[], int], prog: str) -> int:
    """Run a command; an :class:`EdgeError` becomes one ``prog: error: ...`` line and exit 2.

    Ctrl-C exits with 130 after the command's own cleanup (``finally`` blocks) has run.
    """
    try:
        return func()
    except EdgeError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
