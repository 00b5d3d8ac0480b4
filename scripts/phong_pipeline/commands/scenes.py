"""`phong-approx scenes`: the built-in scenes (:mod:`..workers.scenes`), as lines or JSON."""

from __future__ import annotations

import json

from ..workers.scenes import SCENES


def add_arguments(parser) -> None:
    parser.add_argument("--json", action="store_true", help="print a JSON list instead of text lines")


def main(args) -> int:
    if args.json:
        print(json.dumps([{"name": s.name, "description": s.description} for s in SCENES.values()], indent=1))
    else:
        width = max(len(n) for n in SCENES)
        for s in SCENES.values():
            print(f"{s.name:<{width}}  {s.description}")
    return 0
