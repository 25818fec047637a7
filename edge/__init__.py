"""edge-slam runtime: stereo SLAM that ignores dynamic objects, on a small device."""

__version__ = "0.1.0"
