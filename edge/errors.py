"""One exception root for the whole project.

Every module raises a subclass of :class:`EdgeError` with a message that names the file (or the
device, or the option) and what is wrong with it, in one line. The command-line tools catch
``EdgeError`` and print ``error: <message>`` without a traceback; anything else is a bug.
"""

from __future__ import annotations

from pathlib import Path


class EdgeError(Exception):
    """Root of every error this project raises on purpose."""


class InputError(EdgeError):
    """A file, folder or option given by the user is missing or malformed."""

    def __init__(self, path: str | Path | None, problem: str) -> None:
        self.path = None if path is None else Path(path)
        self.problem = problem
        super().__init__(problem if path is None else f"{path}: {problem}")


class CalibrationError(InputError):
    """A calibration is missing, malformed or implausible."""


class RecordingError(InputError):
    """A recording (native or EuRoC) is missing, malformed or inconsistent."""


class TrajectoryError(InputError):
    """A trajectory file is empty, malformed, out of order or cannot be associated."""


class SourceError(EdgeError):
    """A live frame source (camera) failed: not found, no permission, stream stopped."""


class ModelError(InputError):
    """A mask model or its manifest is missing, malformed, or does not match its files."""
