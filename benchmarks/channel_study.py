"""The classic problem at the paper's parameter sets: FE vs analytic, paper vs Hou.

    python benchmarks/channel_study.py --json benchmarks/results/channel.json
    python benchmarks/channel_study.py --quick [--json PATH] [--plot PATH]   # seconds

``--quick``: one case (H = 1, eta = 1, delta = 0.5: uniform rows) at n = 2 unless ``--n``
is given; default outputs ``out/quick/channel.json`` and ``.png`` (git-ignored, so the
committed results stay).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from skporo.io import write_json
from skporo.studies import channel
from skporo.studies.channel import GRADING_RATIO, parse_h_interface

QUICK_DIR = Path(__file__).parents[1] / "out" / "quick"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", default=None,
                   help="default benchmarks/results/channel.json (--quick: out/quick/)")
    p.add_argument("--plot", default=None,
                   help="default benchmarks/results/channel.png (--quick: out/quick/)")
    p.add_argument("--n", type=int, default=None,
                   help="FE cells across Lx = h2/4 (default 8; --quick: 2)")
    p.add_argument("--h-interface", type=parse_h_interface, default="auto",
                   help="height [m] of the rows next to the interface and the layer's wall; "
                   "'auto' (default): 1/16 of the Brinkman length delta*h2; 'none': uniform")
    p.add_argument("--grading-ratio", type=float, default=GRADING_RATIO,
                   help=f"largest ratio of neighbouring row heights (default {GRADING_RATIO})")
    p.add_argument("--quick", action="store_true",
                   help="a tiny run in seconds: one case (H = 1, eta = 1, delta = 0.5), n = 2")
    a = p.parse_args(argv)
    results = QUICK_DIR if a.quick else Path("benchmarks/results")
    json_path = a.json if a.json is not None else str(results / "channel.json")
    plot_path = a.plot if a.plot is not None else str(results / "channel.png")
    n = a.n if a.n is not None else 2 if a.quick else 8
    if a.quick:
        H, eta, delta = [1.0], [1.0], [0.5]
    else:
        H, eta, delta = [1.0, 0.25], [1.0, 2.0], [0.01, 0.1, 0.5]
    out = channel.run(H, eta, delta, 1000.0, n=n, h_interface=a.h_interface,
                      grading_ratio=a.grading_ratio)
    if a.quick:
        out["quick"] = True
    write_json(json_path, out)
    channel.plot(out, plot_path)
    print(f"wrote {json_path}, {plot_path}")


if __name__ == "__main__":
    main()
