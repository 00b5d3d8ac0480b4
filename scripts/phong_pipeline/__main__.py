"""`python -m phong_pipeline ...`: the same as the `phong-approx` command."""

import sys

from .cli import main

sys.exit(main())
