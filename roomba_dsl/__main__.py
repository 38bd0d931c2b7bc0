"""`python -m roomba_dsl` is the `roomba-dsl` command."""

import sys

from roomba_dsl.cli import main

sys.exit(main())
