"""Every example runs in its quick mode and gives a physically sensible number."""

import numpy as np


def test_own_problem_quick():
    from skporo.examples import own_problem

    result, norms = own_problem.main(quick=True)
    p_A = result.field("p:A")
    # squeezing an impermeable platen into the sample pressurises the pore fluid
    assert np.mean(p_A) > 0
    assert np.isfinite(list(norms.values())).all()


def test_readme_library_example_runs():
    """The README's library example runs (coarsened: n=4, 5 steps)."""
    import re
    from pathlib import Path

    text = (Path(__file__).parents[1] / "README.md").read_text()
    code = re.findall(r"```python\n(.*?)```", text, re.S)[0]
    code = code.replace("n=16", "n=4").replace("t_end=0.1", "t_end=0.01") \
        .replace("progress=True", "progress=False")
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)
    assert ns["result"].times[-1] > 0
