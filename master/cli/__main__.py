"""``python -m master.cli``: the command line (`master.cli.main`)."""
import sys

from . import main

sys.exit(main())
