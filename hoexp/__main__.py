import sys

from hoexp.cli import main

sys.exit(main())
