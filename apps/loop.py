"""The loop process (one real-time run): ``python apps/loop.py ...`` is ``hoexp run ...``.

Thin wiring: everything lives in the hoexp package.
"""

import sys

from hoexp.cli import main

if __name__ == "__main__":
    sys.exit(main(["run", *sys.argv[1:]]))
