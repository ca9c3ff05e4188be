"""``python -m dmt22``: the ``dmt22`` command (as ``python -m dmt22.cli``)."""

import sys

from dmt22.cli import main

sys.exit(main())
