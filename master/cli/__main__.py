"""``python -m master.cli``: the command line (`master.cli.main`)."""
import sys

from master.cli import main

sys.exit(main())
