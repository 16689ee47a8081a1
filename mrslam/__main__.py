"""``python -m mrslam``: the same as the ``mrslam`` command."""

import sys

from .cli import main

sys.exit(main())
