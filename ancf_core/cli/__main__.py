"""``python -m ancf_core.cli ...`` is ``ancf ...``."""

import sys

from ancf_core.cli.dispatch import main

sys.exit(main())
