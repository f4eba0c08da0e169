"""Side check of attempt 3: `dpl eval` with the stack's B and D 5 cm from A and E, as paper 000's B and D
stand 5 cm from its trained positions (ours stand 10 cm away). The scene is not changed; only this process
moves B to y = -0.15 m and D to +0.15 m. Arguments go to `dpl eval`:

    python docs/results/qdm/attempt-3/spacing.py --baseline replay-nearest --data STACK --positions B,D \\
        --trials 3 --command-hz 70 --camera-fps 35 --out OUT
"""

from __future__ import annotations

import sys

from dpl_data.cli import main
from teleop.scenes.stack import StackScene

StackScene.positions = {**StackScene.positions, "B": -0.15, "D": 0.15}

if __name__ == "__main__":
    sys.exit(main(["eval", *sys.argv[1:]]))
