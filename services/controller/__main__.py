"""``python -m services.controller``: see :mod:`services.controller.service`."""

import sys

from services.controller.service import main

raise SystemExit(main(sys.argv[1:]))
