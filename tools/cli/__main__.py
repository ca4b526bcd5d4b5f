"""``python -m tools.cli``: how ``upfc-hil run`` starts its two child processes."""

import sys

from tools.cli import main

sys.exit(main())
