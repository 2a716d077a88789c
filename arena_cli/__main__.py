"""``python -m arena_cli``: the same as the ``arena`` command."""

import sys

from arena_cli.main import main

sys.exit(main())
