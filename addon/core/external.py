"""Which files a .blend may make us read: those inside its own folder. Pure Python.

A .blend names other files (image textures, fonts, linked libraries, volumes, caches, sounds) by
absolute paths or by paths relative to its own folder (``//…``); a hostile file can name any file of
the machine (``/home/you/.ssh/id_rsa`` as an "image", ``//../../etc/shadow``). :func:`outside`
``(folder, path)`` is True when ``path``, resolved (``..`` and symbolic links followed), is not in
``folder``: such a reference is not read unless the user allows it (``--allow-external-paths``).
"""

from __future__ import annotations

import os

ALLOW_ENV = "PHONG_APPROX_ALLOW_EXTERNAL_PATHS"


def outside(folder, path) -> bool:
    """True when ``path`` (absolute, or relative to ``folder``) resolves to a place outside ``folder``."""
    base = os.path.realpath(folder)
    target = os.path.realpath(os.path.join(base, path))
    return os.path.commonpath([base, target]) != base


def allowed(env=None) -> bool:
    """Whether this process may read references outside a file's folder (``ALLOW_ENV`` = 1)."""
    return (os.environ if env is None else env).get(ALLOW_ENV, "") == "1"
