"""The runtime's publishing options: --device-id, --zenoh-*, --no-publish, --ros2."""

from __future__ import annotations

import argparse
import os
import re
import socket

from edge.publish.base import NullPublisher, Publisher
from edge.publish.config import MODES, build_zenoh_config
from edge.publish.messages import check_device_id


def default_device_id() -> str:
    """The host name, reduced to the characters a key expression chunk allows."""
    name = re.sub(r"[^A-Za-z0-9_-]", "-", socket.gethostname().split(".")[0])[:64]
    return name or "edge0"


def add_publish_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the publishing options to the runtime's parser (an argument group "publishing")."""
    g = parser.add_argument_group("publishing (Zenoh; see docs/zenoh.md)")
    g.add_argument("--device-id", default=None, metavar="ID",
                   help="publish under edge/ID/... (default: the host name)")
    g.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT",
                   help="connect to a router or peer, e.g. tcp/10.0.0.2:7447 (repeatable; "
                        "retried in the background)")
    g.add_argument("--zenoh-listen", action="append", default=[], metavar="ENDPOINT",
                   help="listen on ENDPOINT (repeatable; default tcp/0.0.0.0:7447 when no "
                        "--zenoh-connect is given)")
    g.add_argument("--zenoh-config", default=None, metavar="FILE",
                   help="a zenoh json5 config (e.g. deploy/zenoh/device-tls.json5); the "
                        "--zenoh-* options are laid over it")
    g.add_argument("--zenoh-mode", choices=MODES[:2], default=None,
                   help="zenoh mode (default peer; multicast scouting is off either way)")
    g.add_argument("--no-publish", action="store_true", help="publish nothing")
    g.add_argument("--ros2", action="store_true",
                   help="also publish geometry_msgs/PoseStamped for ROS 2 nodes on rmw_zenoh")
    g.add_argument("--ros2-domain", type=int, default=None, metavar="N",
                   help="ROS 2 domain id (default: $ROS_DOMAIN_ID or 0)")
    g.add_argument("--ros2-topic", default=None, metavar="TOPIC",
                   help="ROS 2 topic (default /edge/<device-id>/pose)")


def publisher_from_args(args: argparse.Namespace) -> Publisher:
    """The publisher the options ask for (opens the zenoh session; raises EdgeError subclasses
    with one clear line for a bad device id, endpoint or config file)."""
    if args.no_publish:
        return NullPublisher()
    from edge.publish.zenoh_pub import ZenohPublisher

    device = check_device_id(args.device_id or default_device_id())
    conf = build_zenoh_config(connect=args.zenoh_connect, listen=args.zenoh_listen,
                              config_file=args.zenoh_config, mode=args.zenoh_mode,
                              role="device")
    domain = None
    if args.ros2:
        domain = args.ros2_domain if args.ros2_domain is not None else int(
            os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    return ZenohPublisher.open(conf, device, ros2_domain=domain, ros2_topic=args.ros2_topic)
