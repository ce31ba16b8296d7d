"""The classic problem at the paper's parameter sets: FE vs analytic, paper vs Hou.

    python benchmarks/channel_study.py --json benchmarks/results/channel.json
"""

from __future__ import annotations

import argparse

from skporo.channel import channel_figure
from skporo.channel_fem import channel_study
from skporo.io import write_json


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", default="benchmarks/results/channel.json")
    p.add_argument("--plot", default="benchmarks/results/channel.png")
    p.add_argument("--n", type=int, default=8)
    a = p.parse_args(argv)
    H, eta, delta = [1.0, 0.25], [1.0, 2.0], [0.01, 0.1, 0.5]
    out = channel_study(H, eta, delta, 1000.0, n=a.n)
    write_json(a.json, out)
    fem = {(c["H"], c["eta"], c["delta"]): (c["fem"]["Z"], c["fem"]["V"]) for c in out["cases"]}
    channel_figure(H, eta, delta, 1000.0, a.plot, fem=fem)
    print(f"wrote {a.json}, {a.plot}")


if __name__ == "__main__":
    main()
