"""`python -m groundstation` is `swarm`."""
import sys

from groundstation.cli import main

sys.exit(main())
