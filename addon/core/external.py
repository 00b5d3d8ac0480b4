"""Which files a .blend may make us read: those inside its own folder. Pure Python.

A .blend names other files (image textures, fonts, linked libraries, volumes, caches, sounds) by
absolute paths or by paths relative to its own folder (``//…``); a hostile file can name any file of
the machine (``/home/you/.ssh/id_rsa`` as an "image", ``//../../etc/shadow``). :func:`outside`
``(folder, path)`` is True when ``path``, resolved (``..`` and symbolic links followed), is not in
``folder``: such a reference is not read unless the user allows it (``--allow-external-paths``).
"""

from __future__ import annotations

import os
import posixpath
import re

ALLOW_ENV = "PHONG_APPROX_ALLOW_EXTERNAL_PATHS"


def outside(folder, path) -> bool:
    """True when ``path`` (absolute, or relative to ``folder``) resolves to a place outside ``folder``."""
    base = os.path.realpath(folder)
    target = os.path.realpath(os.path.join(base, path))
    return os.path.commonpath([base, target]) != base


def allowed(env=None) -> bool:
    """Whether this process may read references outside a file's folder (``ALLOW_ENV`` = 1)."""
    return (os.environ if env is None else env).get(ALLOW_ENV, "") == "1"


def clean_relative(rel: str) -> str | None:
    """``rel`` (a path relative to a file's folder, ``/`` or ``\\`` separated) normalised, or None
    when it is absolute or climbs out of the folder (``..``)."""
    norm = posixpath.normpath(str(rel).replace("\\", "/"))
    if not norm or norm == "." or norm.startswith("/") or norm.split("/")[0] == ".." or "\x00" in norm \
            or re.match(r"^[A-Za-z]:", norm):
        return None
    return norm
