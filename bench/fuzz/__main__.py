"""``python -m bench.fuzz``: see :mod:`bench.fuzz.run`."""

import sys

from bench.fuzz.run import main

sys.exit(main())
