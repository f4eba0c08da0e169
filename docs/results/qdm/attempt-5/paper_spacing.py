"""Side check of attempt 5: any `dpl` command with the stack's positions at paper 000's spacing.

Paper 000 (Sec. IV-A) puts its three training positions 10 cm apart, with B and D halfway between;
our scene puts each of A-E 10 cm from the next. Only this process moves them, to A..E = -0.10, -0.05,
0, +0.05, +0.10 m along Y; the scene and every committed table keep the 10 cm layout. Arguments go to
`dpl`, so one recipe records, trains and evaluates:

    python docs/results/qdm/attempt-5/paper_spacing.py record --task stack --device script --headless \\
        --episodes 3 --positions A,C,E --out DATA
    python docs/results/qdm/attempt-5/paper_spacing.py train qdm --data DATA ...
    python docs/results/qdm/attempt-5/paper_spacing.py eval RUN --trials 3 --command-hz 70 --camera-fps 35
"""

from __future__ import annotations

import sys

from dpl_data.cli import main
from teleop.scenes.stack import StackScene

PAPER_POSITIONS = {"A": -0.10, "B": -0.05, "C": 0.0, "D": 0.05, "E": 0.10}
StackScene.positions = PAPER_POSITIONS  # all five spots, so nothing of the 10 cm layout is left

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
