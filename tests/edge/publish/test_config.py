"""Zenoh configs from options and files: defaults, overlays, one-line errors."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from edge.publish.config import (
    ZenohConfigError,
    ZenohSessionError,
    build_zenoh_config,
    open_session,
)
from tests.edge.publish.helpers import free_port


def get(conf: Any, key: str) -> Any:
    return json.loads(conf.get_json(key))


def test_device_default_is_peer_without_multicast_listening_on_7447() -> None:
    conf = build_zenoh_config()
    assert get(conf, "mode") == "peer"
    assert get(conf, "scouting/multicast/enabled") is False
    assert get(conf, "listen/endpoints") == ["tcp/0.0.0.0:7447"]
    assert get(conf, "connect/timeout_ms") == 0  # open() never waits for a router
    assert get(conf, "connect/exit_on_failure") is False
    assert get(conf, "connect/retry")["period_max_ms"] == 2000


def test_device_with_connect_only_and_listener_default() -> None:
    conf = build_zenoh_config(connect=["tcp/10.0.0.2:7447"])
    assert get(conf, "connect/endpoints") == ["tcp/10.0.0.2:7447"]
    assert get(conf, "listen/endpoints") != ["tcp/0.0.0.0:7447"]
    lis = build_zenoh_config(role="listener")
    assert get(lis, "connect/endpoints") == ["tcp/127.0.0.1:7447"]
    assert get(lis, "listen/endpoints") == []
    assert get(build_zenoh_config(mode="client", role="listener"), "mode") == "client"


def test_file_is_used_and_options_are_laid_over(tmp_path: Path) -> None:
    f = tmp_path / "z.json5"
    f.write_text("{ // a comment\n mode: 'client', connect: { endpoints: ['tcp/1.2.3.4:7447'] },"
                 " scouting: { multicast: { enabled: false } } }")
    conf = build_zenoh_config(config_file=f)
    assert get(conf, "mode") == "client"
    assert get(conf, "connect/endpoints") == ["tcp/1.2.3.4:7447"]
    conf = build_zenoh_config(config_file=f, connect=["tcp/5.6.7.8:7000"], mode="peer")
    assert get(conf, "connect/endpoints") == ["tcp/5.6.7.8:7000"]
    assert get(conf, "mode") == "peer"


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("{ mode: 'peer',, }",
         "invalid zenoh json5 config: line 1 column 16: expected identifier or string"),
        ("{ mode: 'banana' }", "unknown variant `banana`"),
        ("{ moed: 'peer' }", "unknown field `moed`"),
        ("{ connect: { endpoints: ['bogus'] } }", "Endpoints must be of the form"),
    ],
)
def test_bad_config_file_one_line(tmp_path: Path, text: str, problem: str) -> None:
    f = tmp_path / "bad.json5"
    f.write_text(text)
    with pytest.raises(ZenohConfigError) as info:
        build_zenoh_config(config_file=f)
    msg = str(info.value)
    assert msg.startswith(f"{f}: ")
    assert problem in msg
    assert "\n" not in msg and ".rs:" not in msg


def test_missing_config_file(tmp_path: Path) -> None:
    with pytest.raises(ZenohConfigError, match=r"nope\.json5: zenoh config file not found$"):
        build_zenoh_config(config_file=tmp_path / "nope.json5")


@pytest.mark.parametrize(
    ("connect", "listen", "problem"),
    [
        (["bogus"], [], "--zenoh-connect 'bogus': expected <protocol>/<address>"),
        (["tcp/127.0.0.1:99999"], [], "port 1-65535"),
        (["tcp/127.0.0.1:0"], [], "port 1-65535"),
        (["tcp/localhost"], [], "address must be host:port"),
        ([], ["foo/127.0.0.1:7000"], "--zenoh-listen 'foo/127.0.0.1:7000'"),
    ],
)
def test_bad_endpoints(connect: list[str], listen: list[str], problem: str) -> None:
    with pytest.raises(ZenohConfigError, match=problem.replace("(", r"\(")):
        build_zenoh_config(connect=connect, listen=listen)


def test_bad_mode_and_port_in_use() -> None:
    with pytest.raises(ZenohConfigError, match="mode 'banana' must be one of"):
        build_zenoh_config(mode="banana")
    port = free_port()
    first = open_session(build_zenoh_config(listen=[f"tcp/127.0.0.1:{port}"]), "first")
    try:
        with pytest.raises(ZenohSessionError) as info:
            open_session(build_zenoh_config(listen=[f"tcp/127.0.0.1:{port}"]), "cam0")
        assert str(info.value).startswith("cam0: cannot open the zenoh session: ")
        assert "\n" not in str(info.value) and ".rs:" not in str(info.value)
    finally:
        first.close()


@pytest.mark.parametrize("path", sorted((Path(__file__).parents[3] / "deploy" / "zenoh")
                                        .glob("*.json5")), ids=lambda p: p.name)
def test_shipped_configs_keep_the_default_configs_transmit_queues(path: Path) -> None:
    """zenoh's own 2 batches per priority drop a burst of poses on a loaded machine (the
    TLS/ACL late-listener test lost two that way): every file in deploy/zenoh/ raises them as
    the built-in default config does."""
    default = get(build_zenoh_config(), "transport/link/tx/queue/size")
    shipped = get(build_zenoh_config(config_file=path), "transport/link/tx/queue/size")
    assert default["data_high"] >= 16 and default["data"] >= 8
    assert shipped["data_high"] >= default["data_high"]
    assert shipped["data"] >= default["data"]
