"""``python -m jaxflock`` runs the command line."""
import sys

from jaxflock.cli import main

sys.exit(main())
