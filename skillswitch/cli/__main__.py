"""`python -m skillswitch.cli`: the command line, as the `skillswitch` script runs it."""
import sys

from skillswitch.cli import main

sys.exit(main())
