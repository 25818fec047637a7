"""deploy/zenoh: mutual TLS and the ACL that lets a device publish only under its own id.

A router process runs deploy/zenoh/router-tls-acl.json5 on loopback with certificates made by
deploy/zenoh/make_test_certs.sh (needs openssl); a device (CN cam0) and a listener (CN listener)
connect with device-tls.json5 and listener-tls.json5.
"""

from __future__ import annotations

import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from edge.publish.config import ZenohSessionError, build_zenoh_config, open_session
from edge.publish.messages import PoseMessage, encode_pose, pose_from_T
from edge.publish.subscribe import Subscription
from edge.publish.zenoh_pub import ZenohPublisher
from tests.edge.publish.helpers import REPO, free_port, spawn, stop, wait_ready

DEPLOY = REPO / "deploy" / "zenoh"


def localise(name: str, certs: Path, port: int, out: Path) -> Path:
    text = (DEPLOY / name).read_text()
    text = text.replace('"certs/', f'"{certs}/').replace(":7447", f":{port}")
    path = out / name
    path.write_text(text)
    return path


def _tls_acl_router(tmp_path: Path, *clients: str) -> tuple[Any, Path, int]:
    """Certificates for the router and ``clients`` (CNs), and the mutual-TLS ACL router on a free
    loopback port: ``(router process, certificate folder, port)``."""
    certs = tmp_path / "certs"
    subprocess.run([str(DEPLOY / "make_test_certs.sh"), str(certs), "router", *clients],
                   check=True, capture_output=True, timeout=60)
    port = free_port()
    router = spawn("router", "0", "--config",
                   str(localise("router-tls-acl.json5", certs, port, tmp_path)))
    return router, certs, port


@pytest.mark.slow
def test_mtls_router_acl_device_publishes_only_under_its_own_id(tmp_path: Path) -> None:
    router, certs, port = _tls_acl_router(tmp_path, "cam0", "listener")
    device_conf = localise("device-tls.json5", certs, port, tmp_path)
    listener_conf = localise("listener-tls.json5", certs, port, tmp_path)
    got: list[PoseMessage] = []
    raw: list[str] = []
    presence: list[tuple[str, bool]] = []
    pub = sub = spy = None
    try:
        wait_ready(router)
        sub = Subscription(got.append, conf=build_zenoh_config(config_file=listener_conf),
                           on_presence=lambda d, a: presence.append((d, a)))
        spy = sub._session.declare_subscriber("edge/**", lambda s: raw.append(str(s.key_expr)))
        pub = ZenohPublisher.open(build_zenoh_config(config_file=device_conf), "cam0")
        deadline = time.monotonic() + 10
        while ("cam0", True) not in presence and time.monotonic() < deadline:
            time.sleep(0.05)
        assert ("cam0", True) in presence
        intruder = pose_from_T("cam1", 0, 1, state="ok", map_id=0, T_world_cam=np.eye(4))
        for i in range(20):
            pub.pose(1000 + i, "ok", 0, np.eye(4))
            # the same authenticated session (CN cam0) tries to speak for cam1:
            pub._session.put("edge/cam1/pose", encode_pose(intruder))
            time.sleep(0.01)
        while len(got) < 20 and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        if pub is not None:
            pub.close()
        if spy is not None:
            spy.undeclare()
        if sub is not None:
            sub.close()
        stop(router)
    assert [m.seq for m in got] == list(range(20))
    assert all(m.device == "cam0" for m in got)
    assert "edge/cam1/pose" not in raw
    assert raw.count("edge/cam0/pose") == 20


def test_tls_without_a_client_certificate_is_refused(tmp_path: Path) -> None:
    router, certs, port = _tls_acl_router(tmp_path, "listener")
    try:
        wait_ready(router)
        conf = build_zenoh_config(connect=[f"tls/localhost:{port}"], mode="client",
                                  role="listener")
        conf.insert_json5("transport/link/tls/root_ca_certificate", f'"{certs}/ca.pem"')
        with pytest.raises(ZenohSessionError, match="no-cert: cannot open the zenoh session: "
                           "Unable to connect"):
            open_session(conf, "no-cert")
    finally:
        stop(router)


def _late_listener_behind_the_router(tmp_path: Path, zenoh_cache: int) -> tuple[list[int], Any]:
    """cam0 publishes 30 poses through the mutual-TLS ACL router, then a listener connects
    and subscribes (with history, the default): the seqs it got, and its counters."""
    router, certs, port = _tls_acl_router(tmp_path, "cam0", "listener")
    device_conf = localise("device-tls.json5", certs, port, tmp_path)
    listener_conf = localise("listener-tls.json5", certs, port, tmp_path)
    got: list[int] = []
    pub = sub = None
    try:
        wait_ready(router)
        pub = ZenohPublisher.open(build_zenoh_config(config_file=device_conf), "cam0",
                                  zenoh_cache=zenoh_cache)
        for i in range(30):
            pub.pose(1000 + i, "ok", 0, np.eye(4))
        time.sleep(1.0)  # all 30 handed to the router, which has nobody to give them to
        sub = Subscription(lambda m: got.append(m.seq),
                           conf=build_zenoh_config(config_file=listener_conf))
        deadline = time.monotonic() + 10
        while len(got) < 30 and time.monotonic() < deadline:
            time.sleep(0.05)
        for i in range(30, 35):  # and the live stream goes on after the history
            pub.pose(1000 + i, "ok", 0, np.eye(4))
        while len(got) < 35 and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        if sub is not None:
            sub.close()
        if pub is not None:
            pub.close()
        stop(router)
    assert sub is not None
    return got, sub.counters


@pytest.mark.slow
def test_late_listener_gets_the_history_through_the_acl_router(tmp_path: Path) -> None:
    """zenoh-ext's history (the advanced publisher's cache, queried under
    edge/cam0/pose/@adv/...) passes the ACL: the late listener gets seqs 0..29, then live."""
    got, counters = _late_listener_behind_the_router(tmp_path, zenoh_cache=1024)
    assert got == list(range(35))
    assert counters.missed == 0


@pytest.mark.slow
def test_late_listener_gap_fill_through_the_acl_router(tmp_path: Path) -> None:
    """With a 1-sample zenoh cache the history brings only seq 29; the subscriber's gap fill
    (a query on edge/cam0/pose?since=0;until=28, answered by the device) passes the ACL."""
    got, counters = _late_listener_behind_the_router(tmp_path, zenoh_cache=1)
    assert got == list(range(35))
    assert counters.missed == 0
