"""``python -m results_generator``: docs/results.md and docs/figures/ (``make results``)."""

import sys

from results_generator.generate import main

sys.exit(main())
