"""``python -m ewip_bullet.cli COMMAND ...``: the ``ewip`` command (what ``ewip study`` runs its jobs with)."""

import sys

from . import main

sys.exit(main())
