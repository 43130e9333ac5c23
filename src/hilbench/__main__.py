"""`python -m hilbench` is `hilbench`."""

import sys

from hilbench.cli import main

sys.exit(main())
