"""``edge-train``: the offline trainer.

The trainer (harvest outliers, sliding windows, masks, propagation, training, ONNX export) is not
built yet; until it is, this command says so and exits with status 2 instead of pretending.
"""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="edge-train",
        description="Offline trainer: SLAM outliers -> dynamic-object masks -> ONNX network.",
    )
    parser.parse_args(argv)
    print(
        "edge-train: error: the trainer is not implemented yet; nothing was done (its input, "
        "the outlier log, is written by edge-slam --outlier-log FILE)",
        file=sys.stderr,
    )
    return 2


if __name__ == "__main__":
    sys.exit(main())
