"""`python -m probeopt._cli`."""

import sys

from . import main

sys.exit(main())
