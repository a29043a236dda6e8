"""``python -m pvfc`` is the ``pvfc`` command."""

import sys

from pvfc.cli import main

sys.exit(main())
