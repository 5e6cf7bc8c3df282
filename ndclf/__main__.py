"""``python -m ndclf …``: the same command line as the ``ndclf`` script (e.g. from a source tree
put on ``PYTHONPATH`` without installing it)."""

import sys

from ndclf.cli import main

sys.exit(main())
