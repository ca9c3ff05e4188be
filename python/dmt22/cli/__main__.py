"""``python -m dmt22.cli``: the ``dmt22`` command."""

import sys

from dmt22.cli import main

sys.exit(main())
