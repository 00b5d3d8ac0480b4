"""Names from untrusted .blend files, encoded for where they are used. Pure Python.

A .blend's object, light, material, camera and scene names (and the file's own name) can hold any
Unicode: quotes, newlines, braces, ``#`` directives, ``//`` and ``/*``, control characters, thousands
of characters. None of that may change the SDL POV-Ray parses, an HTML page, a CSV row, a path or a
log line. The pipeline never uses a name as an SDL identifier or string: names reach the SDL only as
the body of a one-line ``//`` comment, through :func:`sdl_comment`.

* :func:`sdl_comment` ``(text, limit=120)``: printable ASCII from a small safe set only; everything
  else as ``\\uXXXX`` / ``\\UXXXXXXXX``; long text cut with a hash of the whole (still unique).
* :func:`display_name` ``(text, limit=80)``: one line for messages and logs (Python ``repr`` escapes,
  so no newline or control character can forge a log line), cut the same way.
* :func:`csv_cell` ``(value)``: a CSV field a spreadsheet shows as text: a string starting with ``=``,
  ``+``, ``-``, ``@``, tab or CR (a formula to Excel/LibreOffice) gets a leading ``'``; numbers pass.
  (The csv module's quoting already takes care of commas, quotes and newlines.)
"""

from __future__ import annotations

import hashlib
import string

# No quote, backslash, slash, star, brace, '#', ';' or '<', '>': nothing POV-Ray's tokenizer could
# read as the end of a comment or the start of a directive, string or block.
SAFE = frozenset(string.ascii_letters + string.digits + " _-.,:+()[]@=%!?^~|$&")


def _digest(text: str) -> str:
    return hashlib.sha1(text.encode("utf-8", "surrogatepass")).hexdigest()[:12]


def _cut(enc: str, original: str, limit: int) -> str:
    if len(enc) <= limit:
        return enc
    return f"{enc[:limit]}...[{len(original)} chars, sha1 {_digest(original)}]"


def sdl_comment(text, limit: int = 120) -> str:
    """``text`` as the body of an SDL ``//`` comment: one line of safe ASCII (module doc)."""
    s = str(text)
    out = []
    for ch in s:
        if ch in SAFE:
            out.append(ch)
        elif ord(ch) < 0x10000:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(f"\\U{ord(ch):08x}")
    return _cut("".join(out), s, limit)


def display_name(text, limit: int = 80) -> str:
    """``text`` quoted on one line for a message or a log (module doc)."""
    s = str(text)
    r = repr(s)
    if len(r) <= limit + 2:
        return r
    return _cut(r, s, limit)


FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def csv_cell(value):
    """``value`` for a CSV cell that no spreadsheet evaluates (module doc)."""
    if isinstance(value, str) and value.startswith(FORMULA_START):
        return "'" + value
    return value
