"""The operator console: ``python apps/console.py ...`` is ``hoexp console ...``.

Thin wiring: everything lives in the hoexp package.
"""

import sys

from hoexp.cli import main

if __name__ == "__main__":
    sys.exit(main(["console", *sys.argv[1:]]))
