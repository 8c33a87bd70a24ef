"""``python -m roadbench.cli``."""

import sys

from roadbench.cli import main

sys.exit(main())
