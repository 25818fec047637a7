"""``edge-slam``: the on-device runtime, and ``edge-slam listen`` for other devices.

``edge-slam [--replay DIR | --camera usb|oak] [options]`` runs the runtime (``edge.run_cmd``);
``edge-slam listen [options]`` subscribes to what a runtime publishes (``edge.publish.listen_cmd``).
"""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else list(argv)
    if args and args[0] == "listen":
        from edge.publish.listen_cmd import main as listen_main

        return listen_main(args[1:])
    from edge.run_cmd import main as run_main

    return run_main(args)


if __name__ == "__main__":
    sys.exit(main())
