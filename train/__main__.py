"""``python -m robotmover.train ...`` is ``robotmover train ...`` (e.g. under torchrun)."""

import sys

from robotmover.cli import main

sys.exit(main(["train", *sys.argv[1:]]))
