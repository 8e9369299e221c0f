"""``python -m samara_ctrl``: the ``samara-ctrl`` command line."""

import sys

from samara_ctrl.cli import main

if __name__ == "__main__":
    sys.exit(main())
