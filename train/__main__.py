"""`python -m train MODEL ...` is `dpl train MODEL ...` (torchrun starts this for data-parallel training)."""

import sys

from dpl_data.cli import main

sys.exit(main(["train", *sys.argv[1:]]))
