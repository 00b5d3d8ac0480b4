"""The methods outside Blender: GLSL, HLSL, C, CUDA and MaterialX generated from the ``Op`` programs.

``export(lang, methods)`` returns the source of one file; nothing is written by hand per method.
"""

from __future__ import annotations

LANGS = ("glsl", "hlsl", "c", "cuda", "mtlx")
EXTENSIONS = {"glsl": "glsl", "hlsl": "hlsl", "c": "h", "cuda": "cuh", "mtlx": "mtlx"}


def export(lang: str, methods=None, max_errors=None) -> str:
    """The file for ``lang`` with one function (or nodedef) per method (ids or Method objects)."""
    import importlib

    if lang not in LANGS:
        raise ValueError(f"unknown language {lang!r}; known: {', '.join(LANGS)}")
    return importlib.import_module(f"{__name__}.{lang}").export(methods, max_errors)


def file_name(lang: str) -> str:
    return f"phong_approx.{EXTENSIONS[lang]}"
