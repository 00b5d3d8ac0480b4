# The docs site: `make docs` builds it strictly (every warning an error) into a temporary folder;
# `.venv/bin/mkdocs serve` shows it while editing. The command-line pages and the changelog are made
# at build time by scripts/mkdocs_hooks.py.
site_name: Phong Approx
site_description: Cheap approximations of the Phong highlight, measured
docs_dir: docs
strict: true
theme:
  name: material
  font: false  # no web fonts: the site reads offline
  features:
    - navigation.sections
    - navigation.indexes
    - toc.follow
    - search.highlight
hooks:
  - scripts/mkdocs_hooks.py
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - admonition
  - attr_list
  - pymdownx.superfences
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Install: install.md
  - The methods and the paper: methods.md
  - The Blender extension:
      - extension/index.md
      - Compare with POV-Ray: extension/compare.md
      - Windows and macOS: extension/platforms.md
  - The pipeline:
      - Comparing (run): pipeline/run.md
      - Where the difference is: pipeline/where.md
      - Which method for each material (advise): pipeline/advise.md
      - Batches: pipeline/batches.md
      - Every option of run: pipeline/run-options.md
      - Limits: pipeline/limits.md
      - CI gates: pipeline/ci-gates.md
      - The cache: pipeline/cache.md
      - Scaling out (Dask): pipeline/scaling-out.md
      - Your own files: pipeline/your-files.md
      - Big scenes: pipeline/big-scenes.md
  - Security: security.md
  - Shader export: shader-export.md
  - Cost and choose: cost.md
  - Every command: commands.md
  - Architecture: architecture.md
  - Testing: testing.md
  - Benchmarks:
      - benchmarks/index.md
      - 2026-12-14: benchmarks/2026-12-14.md
      - 2026-12-16: benchmarks/2026-12-16.md
      - 2026-12-23: benchmarks/2026-12-23.md
      - 2026-12-23, evening: benchmarks/2026-12-23-evening.md
      - 2026-12-24: benchmarks/2026-12-24.md
      - User files: benchmarks/corpus.md
      - Big scenes: benchmarks/big-scenes.md
  - Changelog: changelog.md
