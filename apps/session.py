"""A headless session process: ``python apps/session.py PLAN --subject S [--clock fast|realtime]``."""

import sys

from hoexp.cli import main

if __name__ == "__main__":
    sys.exit(main(["session", *sys.argv[1:]]))
