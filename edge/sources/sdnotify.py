"""systemd's notify protocol without a systemd dependency: datagrams to ``$NOTIFY_SOCKET``.

With ``Type=notify`` and ``WatchdogSec=`` in the unit (deploy/systemd/edge-slam.service), systemd
sets ``NOTIFY_SOCKET`` (a Unix datagram socket path; a leading ``@`` means the abstract namespace)
and ``WATCHDOG_USEC``. The service says ``READY=1`` once the camera streams, sends ``WATCHDOG=1``
at least every ``WATCHDOG_USEC``, ``STATUS=...`` for ``systemctl status``, and ``STOPPING=1`` on
the way out. If it stops pinging (a hung camera read, a deadlock), systemd kills and restarts it.
Outside systemd every call is a no-op that returns False.
"""

from __future__ import annotations

import logging
import os
import socket
import time
from collections.abc import Callable, Mapping

logger = logging.getLogger(__name__)


class SystemdNotifier:
    """Talks to the service manager if there is one.

    ``environ`` defaults to ``os.environ``; ``clock_s`` (monotonic seconds) paces :meth:`tick`.
    """

    def __init__(self, environ: Mapping[str, str] | None = None,
                 clock_s: Callable[[], float] = time.monotonic) -> None:
        env = os.environ if environ is None else environ
        self._address = self._socket_address(env.get("NOTIFY_SOCKET", ""))
        self._clock = clock_s
        self.watchdog_interval_s = self._watchdog_interval(env)
        self._last_ping: float | None = None

    @staticmethod
    def _socket_address(raw: str) -> str | None:
        if not raw:
            return None
        return "\0" + raw[1:] if raw.startswith("@") else raw

    @staticmethod
    def _watchdog_interval(env: Mapping[str, str]) -> float | None:
        usec = env.get("WATCHDOG_USEC", "")
        pid = env.get("WATCHDOG_PID", "")
        if not usec.isdigit() or int(usec) == 0:
            return None
        if pid and pid.isdigit() and int(pid) != os.getpid():
            return None  # meant for another process (e.g. a wrapper script)
        return int(usec) / 1e6

    @property
    def enabled(self) -> bool:
        """True when running under a service manager that listens."""
        return self._address is not None

    def notify(self, message: str) -> bool:
        """Send one ``KEY=value`` (newline-separated for several) datagram; True if sent."""
        if self._address is None:
            return False
        try:
            with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC) as sock:
                sock.connect(self._address)
                sock.sendall(message.encode("utf-8"))
        except OSError as exc:
            logger.warning("sd_notify to %r failed: %s", self._address, exc)
            return False
        return True

    def ready(self, status: str | None = None) -> bool:
        return self.notify("READY=1" + ("" if status is None else f"\nSTATUS={status}"))

    def status(self, text: str) -> bool:
        return self.notify(f"STATUS={text}")

    def stopping(self) -> bool:
        return self.notify("STOPPING=1")

    def ping(self) -> bool:
        """``WATCHDOG=1`` now."""
        self._last_ping = self._clock()
        return self.notify("WATCHDOG=1")

    def tick(self) -> bool:
        """Ping if half the watchdog interval has passed since the last ping; call per frame."""
        if self.watchdog_interval_s is None or self._address is None:
            return False
        now = self._clock()
        if self._last_ping is not None and now - self._last_ping < self.watchdog_interval_s / 2:
            return False
        return self.ping()
