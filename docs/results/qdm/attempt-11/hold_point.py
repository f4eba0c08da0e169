"""`dpl eval` with one attention point's x held at a value: does the policy need what that point shows?

    python hold_point.py K X eval SNAP --weights ema --positions D --trials 10 --command-hz 70 --camera-fps 35 \
        --workers 1 --out OUT

The encoder's point K (0-based) gets x = X in every frame the policy sees. Only with `--workers 1`: trials in
worker processes import the encoder afresh, unheld.
"""

import sys

from train.models import qdm


def main() -> None:
    point, value = int(sys.argv[1]), float(sys.argv[2])
    if "--workers" in sys.argv and sys.argv[sys.argv.index("--workers") + 1] != "1":
        sys.exit("hold_point.py: the hold reaches only trials run in this process: --workers 1")
    encode = qdm.PointEncoder.forward

    def held(self, images):
        points = encode(self, images).clone()
        points[..., point, 0] = value
        return points

    qdm.PointEncoder.forward = held
    from dpl_data.cli import main as dpl

    sys.argv = ["dpl", *sys.argv[3:]]
    dpl()


if __name__ == "__main__":
    main()
