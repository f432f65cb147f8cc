"""`python -m jaxdrill ...`: the same as the `jaxdrill` command."""

import sys

from .cli import main

sys.exit(main())
