"""The motion-platform stand-in: ``python apps/motion_platform.py ...`` is ``hoexp platform ...``.

Thin wiring: everything lives in the hoexp package.
"""

import sys

from hoexp.cli import main

if __name__ == "__main__":
    sys.exit(main(["platform", *sys.argv[1:]]))
