"""Building the ``zenoh.Config`` for a device (publisher) or a listener, and opening a session.

Defaults (no ``--zenoh-config`` file):

* mode ``peer``; **multicast scouting off** (no scouting traffic on a shared network; peers are
  found only through the endpoints given and through gossip from the nodes they connect to);
* a device with neither ``--zenoh-connect`` nor ``--zenoh-listen`` listens on
  ``tcp/0.0.0.0:7447`` (:data:`DEFAULT_DEVICE_LISTEN`) so ``edge-slam listen`` (which connects to
  ``tcp/127.0.0.1:7447`` by default, :data:`DEFAULT_LISTENER_CONNECT`) or another machine can
  reach it; with ``--zenoh-connect`` only, it listens on an OS-chosen port (``tcp/[::]:0``, zenoh's
  peer default) so peers told about it by gossip can connect directly;
* transmit queues of 16 batches for poses (priority DATA_HIGH) and 8 for status, instead of 2;
* connect endpoints are retried in the background for ever (first retry after 250 ms, backing
  off to 2 s): ``zenoh.open`` returns at once even when the router is not up yet, and the session
  reconnects by itself when a router dies and comes back.

With ``--zenoh-config FILE`` the file is used as it is and only the options given explicitly
(mode, ``--zenoh-connect``, ``--zenoh-listen``) are laid over it.
"""

from __future__ import annotations

import json
import logging
import re
from collections.abc import Sequence
from pathlib import Path

import zenoh

from edge.errors import EdgeError, InputError

log = logging.getLogger(__name__)

DEFAULT_DEVICE_LISTEN = "tcp/0.0.0.0:7447"
DEFAULT_LISTENER_CONNECT = "tcp/127.0.0.1:7447"
MODES = ("peer", "client", "router")
_RETRY = '{"period_init_ms": 250, "period_max_ms": 2000, "period_increase_factor": 2}'
_ENDPOINT = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream|unixpipe|serial|vsock)/(.+)$")
_HOST_PORT = re.compile(r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d+)$")


class ZenohConfigError(InputError):
    """A zenoh config file or endpoint option is missing or malformed."""


class ZenohSessionError(EdgeError):
    """A zenoh session could not be opened (port in use, TLS files unreadable, ...)."""


def clean_zenoh_error(exc: BaseException) -> str:
    """One readable line from a ``zenoh.ZError`` (drops Rust source locations and newlines)."""
    text = str(exc)
    match = re.search(r'msg: "(.*?)", location', text)
    if match:
        text = match.group(1)
    text = re.sub(r"\s+at\s+\S+\.rs:\d+\.?", "", text)
    pest = re.search(r"-->\s*(\d+):(\d+).*?\n\s*=\s*(.+)$", text, re.S)
    if pest:  # a json5 syntax error, drawn over several lines
        return f"line {pest.group(1)} column {pest.group(2)}: {pest.group(3).strip()}"
    text = " ".join(line.strip(" |") for line in text.splitlines() if line.strip(" |"))
    return re.sub(r"\s+", " ", text).strip() or type(exc).__name__


def check_endpoint(endpoint: str, option: str, listen: bool = False) -> str:
    """Validate ``<protocol>/<address>`` and, for IP protocols, ``host:port``; return it."""
    match = _ENDPOINT.match(endpoint)
    if not match:
        raise ZenohConfigError(
            None, f"{option} {endpoint!r}: expected <protocol>/<address>, e.g. tcp/127.0.0.1:7447"
        )
    proto, address = match.groups()
    if proto in ("tcp", "udp", "tls", "quic", "ws"):
        address = address.split("#")[0].split("?")[0]
        hp = _HOST_PORT.match(address)
        low = 0 if listen else 1
        if not hp or not low <= int(hp.group(2)) <= 65535:
            raise ZenohConfigError(
                None, f"{option} {endpoint!r}: address must be host:port with port {low}-65535"
            )
    return endpoint


def build_zenoh_config(
    *,
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    config_file: str | Path | None = None,
    mode: str | None = None,
    role: str = "device",
) -> zenoh.Config:
    """The config for a device (``role="device"``) or a listener (``role="listener"``).

    Raises :class:`ZenohConfigError` (one line naming the file or option) for a missing or
    invalid file, an unknown mode or a malformed endpoint.
    """
    names = ("--connect", "--listen") if role == "listener" else ("--zenoh-connect",
                                                                  "--zenoh-listen")
    connect = [check_endpoint(e, names[0]) for e in connect]
    listen = [check_endpoint(e, names[1], listen=True) for e in listen]
    if mode is not None and mode not in MODES:
        raise ZenohConfigError(None, f"mode {mode!r} must be one of {', '.join(MODES)}")
    if config_file is not None:
        conf = _load_file(Path(config_file))
    else:
        conf = zenoh.Config()
        _insert(conf, "mode", f'"{mode or "peer"}"')
        _insert(conf, "scouting/multicast/enabled", "false")
        # A device never waits for its endpoints; a listener waits up to 2 s so that its first
        # query (the late joiner's latest pose) already reaches the device.
        _insert(conf, "connect/timeout_ms", "2000" if role == "listener" else "0")
        _insert(conf, "connect/exit_on_failure", "false")
        _insert(conf, "connect/retry", _RETRY)
        # Deeper transmit queues for poses (DATA_HIGH) and status (DATA): a receiver or network
        # task stalled for a few ms on a loaded machine no longer costs poses. Still DROP: a
        # full queue drops after zenoh's 1 ms wait, it never blocks for long.
        _insert(conf, "transport/link/tx/queue/size/data_high", "16")
        _insert(conf, "transport/link/tx/queue/size/data", "8")
        if role == "device" and not connect and not listen:
            listen = [DEFAULT_DEVICE_LISTEN]
        if role == "listener":
            if not connect and not listen:
                connect = [DEFAULT_LISTENER_CONNECT]
            if not listen:
                _insert(conf, "listen/endpoints", "[]")
    if mode is not None and config_file is not None:
        _insert(conf, "mode", f'"{mode}"')
    if connect:
        _insert(conf, "connect/endpoints", _json_list(connect))
    if listen:
        _insert(conf, "listen/endpoints", _json_list(listen))
    return conf


def open_session(conf: zenoh.Config, what: str) -> zenoh.Session:
    """``zenoh.open`` with a one-line :class:`ZenohSessionError` instead of a Rust error.

    A port already taken (another ``edge-slam`` on this machine listens on 7447 by default)
    gets advice on what to do instead.
    """
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        text = clean_zenoh_error(exc)
        if "Address already in use" in text or "address in use" in text.lower():
            text += (". Another process listens there (a second edge-slam on this machine?): "
                     + _PORT_ADVICE.get(what.split(maxsplit=1)[0], _PORT_ADVICE["publisher"]))
        raise ZenohSessionError(f"{what}: cannot open the zenoh session: {text}") from None


_PORT_ADVICE = {
    "publisher": ("pass --no-publish, or --zenoh-listen tcp/0.0.0.0:<another port>, or run a "
                  "zenoh router and --zenoh-connect to it"),
    "subscriber": "pass --listen with another port, or --connect to the device or a router",
}


def describe_endpoints(conf: zenoh.Config) -> str:
    """``"connect tcp/a:1"`` (or ``"listen tcp/0.0.0.0:7447"`` when nothing is connected to):
    the endpoints a config names explicitly, for messages; "" when it names none."""
    for key in ("connect", "listen"):
        try:
            raw = json.loads(conf.get_json(f"{key}/endpoints"))
        except (zenoh.ZError, ValueError):
            continue
        # zenoh's own defaults are a per-mode mapping; only an explicit list is worth naming
        if isinstance(raw, list) and raw:
            return f"{key} {', '.join(str(e) for e in raw)}"
    return ""


def close_session(session: zenoh.Session, what: str) -> None:
    """Close a session, logging (not raising) if zenoh times out (a stalled peer)."""
    try:
        session.close()
    except zenoh.ZError as exc:
        log.warning("%s: closing the zenoh session: %s", what, clean_zenoh_error(exc))


def _load_file(path: Path) -> zenoh.Config:
    if not path.is_file():
        raise ZenohConfigError(path, "zenoh config file not found")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ZenohConfigError(path, f"cannot read the zenoh config: {exc}") from None
    try:
        return zenoh.Config.from_json5(text)
    except zenoh.ZError as exc:
        raise ZenohConfigError(path, f"invalid zenoh json5 config: {clean_zenoh_error(exc)}"
                               ) from None


def _insert(conf: zenoh.Config, key: str, value: str) -> None:
    try:
        conf.insert_json5(key, value)
    except zenoh.ZError as exc:
        raise ZenohConfigError(None, f"zenoh config {key}={value}: {clean_zenoh_error(exc)}"
                               ) from None


def _json_list(items: Sequence[str]) -> str:
    return json.dumps(list(items))
