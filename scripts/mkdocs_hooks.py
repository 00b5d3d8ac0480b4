"""mkdocs hooks (mkdocs.yml ``hooks:``): pages made at build time, never committed.

* the command-line reference, from the commands' argparse parsers (``gen_cli_docs.py``);
* the changelog, ``CHANGELOG.md`` at the repository's root, as the site's ``changelog.md``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from mkdocs.structure.files import File

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import gen_cli_docs  # noqa: E402  (beside this file, which mkdocs loads by path)


def on_files(files, config):
    for uri, text in gen_cli_docs.pages().items():
        files.append(File.generated(config, uri, content=text))
    files.append(File.generated(config, "changelog.md", content=(HERE.parent / "CHANGELOG.md").read_text()))
    return files
