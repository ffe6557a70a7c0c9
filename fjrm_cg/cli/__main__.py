"""``python -m fjrm_cg.cli``: the ``fjrm-cg`` command."""

import sys

from . import main

sys.exit(main())
