"""``python -m mjflap.cli``: the ``mjflap`` command."""

import sys

from mjflap.cli import main

sys.exit(main())
