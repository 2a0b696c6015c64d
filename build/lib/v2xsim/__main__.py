"""`python -m v2xsim` is the same as the `v2xsim` command."""

import sys

from v2xsim.cli import main

sys.exit(main())
