"""`python -m jaxdrill.cli ...`: the same as the `jaxdrill` command (as before the package split)."""

import sys

from . import main

sys.exit(main())
