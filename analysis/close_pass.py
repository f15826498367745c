"""The close-pass figure: a pursuer overtakes a relaxed 16-bird flock 4 m off its flank, under
eq. (5) and under the escape response (jaxflock.analysis.close_pass).

    python analysis/close_pass.py --out studies/escape
"""
import argparse
import os

from jaxflock.analysis import close_pass


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="studies/escape", help="folder of the figure")
    ap.add_argument("--miss", type=float, default=4.0,
                    help="lateral miss distance from the flock's flank, m")
    args = ap.parse_args()
    r = close_pass.run(miss=args.miss)
    path = close_pass.figure(r, os.path.join(args.out, "close_pass.png"), R_esc=7.0)
    print(path)


if __name__ == "__main__":
    main()
