"""The analysis service process: ``python apps/analysis_service.py [--out DIR] [--station S]``.

Thin wiring: everything lives in :mod:`hoexp.analysis.service`.
"""

import sys

from hoexp.cli import main

if __name__ == "__main__":
    sys.exit(main(["analysis-service", *sys.argv[1:]]))
