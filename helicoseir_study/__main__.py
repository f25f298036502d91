"""``python -m helicoseir_study ...`` is ``ancf helicoseir ...``."""

import sys

from ancf_core.cli import main

if __name__ == "__main__":
    sys.exit(main(["helicoseir", *sys.argv[1:]]))
