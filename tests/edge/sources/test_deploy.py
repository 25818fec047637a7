"""deploy/ agrees with the code: device ids, the service's group, the example calibration."""

from __future__ import annotations

import re
from pathlib import Path

from edge.sources.mynteye import DEFAULT_MODE, load_mynteye_calibration
from edge.sources.usb_discovery import MYNTEYE_IMU, MYNTEYE_VIDEO, UDEV_RULE

DEPLOY = Path(__file__).parents[3] / "deploy"
RULES = DEPLOY.parent / UDEV_RULE


def rule_lines() -> list[str]:
    return [line for line in RULES.read_text().splitlines() if line and not line.startswith("#")]


def unit_settings() -> dict[str, str]:
    settings = {}
    for line in (DEPLOY / "systemd" / "edge-slam.service").read_text().splitlines():
        if "=" in line and not line.startswith(("#", "[")):
            key, _, value = line.partition("=")
            settings[key.strip()] = value.strip()
    return settings


def test_udev_rule_covers_the_ids_discovery_looks_for() -> None:
    ids = {(m.group(1), m.group(2)) for line in rule_lines()
           for m in [re.search(r'idVendor}=="(\w+)".*idProduct}=="(\w+)"', line)] if m}
    for device in (MYNTEYE_VIDEO, MYNTEYE_IMU):
        assert (f"{device.vendor_id:04x}", f"{device.product_id:04x}") in ids
    assert any('idVendor}=="03e7"' in line for line in rule_lines())  # OAK
    assert any("video4linux" in line for line in rule_lines())  # the /dev/videoN nodes


def test_udev_rule_grants_the_group_the_service_runs_as_and_no_world_access() -> None:
    groups = {m.group(1) for line in rule_lines() for m in [re.search(r'GROUP="([^"]+)"', line)]
              if m}
    modes = {m.group(1) for line in rule_lines() for m in [re.search(r'MODE="(\d+)"', line)] if m}
    unit = unit_settings()
    assert groups == {unit["Group"]} and unit["User"] == unit["Group"] == "edge-slam"
    assert modes == {"0660"}


def test_service_restarts_and_is_watched() -> None:
    unit = unit_settings()
    assert unit["Type"] == "notify" and int(unit["WatchdogSec"]) > 0
    assert unit["Restart"] == "on-failure"
    assert unit["ExecStart"].split()[0].endswith("/bin/edge-slam")


def test_example_calibration_is_valid_for_the_default_mode() -> None:
    calib, rect = load_mynteye_calibration(DEPLOY / "config" / "calibration.d1000-120.example.yaml",
                                           DEFAULT_MODE)
    assert calib.left.size == DEFAULT_MODE.eye_size
    assert abs(calib.baseline_m - 0.12) < 1e-12 and rect is None


def test_the_unit_gives_numba_a_writable_cache_and_lets_it_map_compiled_code() -> None:
    # ProtectSystem=strict makes the install read-only and ProtectHome hides ~/.cache: without a
    # cache directory under the state directory every start compiles the kernels again
    s = unit_settings()
    env = dict(v.split("=", 1) for v in [s.get("Environment", "")] if "=" in v)
    cache = env.get("NUMBA_CACHE_DIR", "")
    assert cache.startswith(s["ReadWritePaths"] + "/")
    assert cache.startswith("/var/lib/" + s["StateDirectory"] + "/")
    assert s.get("MemoryDenyWriteExecute", "no") == "no"  # numba's kernels are executable maps
