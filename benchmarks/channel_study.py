"""The classic problem at the paper's parameter sets: FE vs analytic, paper vs Hou.

    python benchmarks/channel_study.py --json benchmarks/results/channel.json
"""

from __future__ import annotations

import argparse

from skporo.io import write_json
from skporo.studies.channel import GRADING_RATIO, channel_study, parse_h_interface
from skporo.studies.channel_analytic import channel_figure


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", default="benchmarks/results/channel.json")
    p.add_argument("--plot", default="benchmarks/results/channel.png")
    p.add_argument("--n", type=int, default=8, help="FE cells across Lx = h2/4")
    p.add_argument("--h-interface", type=parse_h_interface, default="auto",
                   help="height [m] of the rows next to the interface and the layer's wall; "
                   "'auto' (default): 1/16 of the Brinkman length delta*h2; 'none': uniform")
    p.add_argument("--grading-ratio", type=float, default=GRADING_RATIO,
                   help=f"largest ratio of neighbouring row heights (default {GRADING_RATIO})")
    a = p.parse_args(argv)
    H, eta, delta = [1.0, 0.25], [1.0, 2.0], [0.01, 0.1, 0.5]
    out = channel_study(H, eta, delta, 1000.0, n=a.n, h_interface=a.h_interface,
                        grading_ratio=a.grading_ratio)
    write_json(a.json, out)
    fem = {(c["H"], c["eta"], c["delta"]): (c["fem"]["Z"], c["fem"]["V"]) for c in out["cases"]}
    channel_figure(H, eta, delta, 1000.0, a.plot, fem=fem)
    print(f"wrote {a.json}, {a.plot}")


if __name__ == "__main__":
    main()
