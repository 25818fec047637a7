"""The vocabulary of tracking: its states, settings, result, and the protocols it calls."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from edge.slam.frame import Frame
from edge.slam.keyframe import KeyFrame
from edge.slam.map import Map

F64 = NDArray[np.float64]


class TrackingState(Enum):
    """initializing -> ok <-> lost (and back to initializing when a new map starts)."""

    INITIALIZING = "initializing"
    OK = "ok"
    LOST = "lost"


class KeyframeSink(Protocol):
    """Where new keyframes go (the local-mapping worker)."""

    def insert_keyframe(self, kf: KeyFrame) -> None: ...

    def is_idle(self) -> bool: ...

    def queue_size(self) -> int: ...

    def interrupt_ba(self) -> None:
        """Ask a running local bundle adjustment to stop (a keyframe is wanted)."""


class Initializer(Protocol):
    """Builds the first map from the incoming frames (stereo: one frame; mono: two views)."""

    def try_initialize(self, frame: Frame, slam_map: Map) -> KeyFrame | None: ...

    def set_anchor(self, T_cam_world: F64 | None) -> None: ...


@dataclass(frozen=True)
class TrackingConfig:
    """Thresholds of the tracker (ORB-SLAM2 values unless said otherwise)."""

    mono: bool = False
    fps: float = 20.0
    motion_radius_px: float = 7.0
    local_map_radius_px: float = 4.0
    min_motion_matches: int = 20
    min_frame_inliers: int = 10
    min_reference_matches: int = 15
    min_local_inliers: int = 30
    min_local_inliers_after_reloc: int = 50
    local_keyframes: int = 10
    close_depth_baselines: float = 35.0
    new_map_after_lost: int = 40
    #: Monocular: frames kept while initialising, localised once the first map exists.
    pending_frames: int = 60
    #: Stereo: a keyframe's new close points must not have moved since a frame tracked about
    #: 0.15 s earlier, nor have been seen elsewhere by one about 0.6 s earlier
    #: (:mod:`edge.slam.point_motion`; not in ORB-SLAM2).
    check_new_point_motion: bool = True


@dataclass(frozen=True)
class TrackResult:
    """What tracking made of one frame; ``T_world_cam`` is None unless ``state`` is OK."""

    state: TrackingState
    T_world_cam: F64 | None
    n_matches: int
    n_inliers: int
    new_keyframe: bool
    map_id: int
    event: str | None = None
    #: Earlier frames (monocular initialisation) localised against the new map, oldest first:
    #: they were not tracked when they came in and now are; emit them before this frame.
    recovered: tuple[Frame, ...] = ()
