"""Checking output paths before the first frame, so a bad one fails in one line at once.

A run that fails only when it first writes (or, worse, at the very end, after the whole session)
wastes the run and may leave a ``.part`` file. Every ``--trajectory``, ``--outlier-log``,
``--plot``, ``--save-masks`` and ``--record`` path goes through one of these two checks when the
writer is created, before any frame is processed.
"""

from __future__ import annotations

import os
from pathlib import Path

from edge.errors import InputError


def check_output_file(path: str | Path, option: str, *, make_parents: bool = False) -> Path:
    """``path`` as a :class:`Path` if a file can be created or replaced there.

    ``make_parents``: a missing folder is fine if it can be created (the writer creates it);
    otherwise the folder must exist. Nothing is created here.

    Raises:
        InputError: naming ``option``: the path is a folder, its folder does not exist (or is
            not a folder), or the folder (or an existing file) is not writable.
    """
    out = Path(path)
    if out.is_dir():
        raise InputError(out, f"{option} names a folder; give a file name inside it")
    parent = out.parent
    if not parent.exists():
        if not make_parents:
            raise InputError(out, f"{option}: the folder {str(parent)!r} does not exist")
        check_output_dir(parent, option)
        return out
    if not parent.is_dir():
        raise InputError(out, f"{option}: {str(parent)!r} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(out, f"{option}: the folder {str(parent)!r} is not writable")
    if out.exists() and not os.access(out, os.W_OK):
        raise InputError(out, f"{option}: the file exists and is not writable")
    return out


def check_output_dir(path: str | Path, option: str) -> Path:
    """``path`` as a :class:`Path` if it is (or can be made) a writable folder; not created.

    Raises:
        InputError: naming ``option``: the path is a file, or the nearest existing folder
            above it is not writable.
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError(out, f"{option} names a file; it needs a folder")
    probe = out
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise InputError(out, f"{option}: {str(probe)!r} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(out, f"{option}: {str(probe)!r} is not writable")
    return out
