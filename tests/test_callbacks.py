"""Dimension-generic data callbacks (issue #24, rooms): every callback of a Problem takes
the points as one array ``x`` of shape ``(dim, n)``; the form with the coordinates split
(``X, Y[, Z]``) keeps working, read from the signature (``skporo.model.callbacks``); the
2D/3D twins (``bend_interfaces``, the inclusion studies) share one code path."""

from __future__ import annotations

import numpy as np
import pytest

from skporo.fem.mesh import bend_interfaces, bend_interfaces_3d, stacked_boxes, stacked_rectangles
from skporo.model import callbacks
from skporo.model.materials import Material
from skporo.model.problem import Dirichlet, InterfaceSpec, Problem, Traction
from skporo.solver import Solver, SolverOptions

L = 1e-2


# -- one problem, written once for 2D and 3D, in the x form ------------------------------
def u_top(x, t, k):
    return np.full(x.shape[1], -2e-5 * t / 0.02)


def v_top(x, t, k):
    return np.full(x.shape[1], -1e-3)


def mixture_traction(x, t, k):            # on the left side [Pa]
    g = np.zeros_like(x)
    g[0] = 5.0 * (1.0 + x[1] / L)
    return g


def fluid_traction(x, t, k):              # on the right side: a stress (dim, dim, n) [Pa]
    dim = x.shape[0]
    return -2.0 * (1.0 + x[1] / L) * np.eye(dim)[:, :, None] + 0 * x[0]


def body(x, t, k):                        # [N/m^3]
    g = np.zeros_like(x)
    g[1] = -98.1 * (1.0 + x[0] / L) * (2.0 if k == "B" else 1.0)
    return g


def initial(key, x, where):
    if key in ("u_s", "v_s", "v_f"):
        return 1e-7 * np.sin(np.pi * x / L) if key == "u_s" else np.zeros_like(x)
    return 30.0 * x[1] / L if key == "p" else 15.0 + 0 * x[0]


def history(key, x, where, t):
    return (1.0 + 10 * t) * np.asarray(initial(key, x, where))


def iota_value(x, t, s):
    return 15.0 + 100.0 * t + 0 * x[0]


def build(dim, data, split=False):
    """The problem in ``dim`` dimensions with initial data (``data="initial"``) or a
    history (``"history"``); ``split``: every callback converted to the split form."""
    mesh = stacked_rectangles(n=2) if dim == 2 else stacked_boxes(n=1)
    def conv(f, kind):
        return to_split(f, kind, dim) if split else f

    mats = {"A": Material(phi_Rs=0.4, kappa_s=1e-9, mu_Re=1e3),
            "B": Material(phi_Rs=0.6, kappa_s=1e-10, mu_Re=2e3)}
    fields = {"initial": conv(initial, "initial")} if data == "initial" else \
        {"history": conv(history, "history")}
    return Problem(
        mesh, mats, {"S": InterfaceSpec("A", "B", 1e3)},
        dirichlet=[Dirichlet("u", ("bottom",), 0.0),
                   Dirichlet("u", ("top",), conv(u_top, "value"), component=1),
                   Dirichlet("v", ("bottom",), 0.0, component=1),
                   Dirichlet("v", ("top",), conv(v_top, "value"), component=1),
                   Dirichlet("v", ("left",), 0.0, component=0)],
        tractions=[Traction("mixture", ("left",), conv(mixture_traction, "value")),
                   Traction("fluid", ("right",), conv(fluid_traction, "value"))],
        body_force_solid=conv(body, "value"), body_force_fluid=conv(body, "value"),
        iota_value=conv(iota_value, "value"), **fields)


def to_split(f, kind, dim):
    """``f`` (x form) as the split-form callback a user writes for ``dim`` dimensions
    (named parameters ``X, Y[, Z]``)."""
    def value2(X, Y, t, k):
        return f(np.array([X, Y]), t, k)

    def value3(X, Y, Z, t, k):
        return f(np.array([X, Y, Z]), t, k)

    def initial2(key, X, Y, where):
        return f(key, np.array([X, Y]), where)

    def initial3(key, X, Y, Z, where):
        return f(key, np.array([X, Y, Z]), where)

    def history2(key, X, Y, where, t):
        return f(key, np.array([X, Y]), where, t)

    def history3(key, X, Y, Z, where, t):
        return f(key, np.array([X, Y, Z]), where, t)

    return {"value": (value2, value3), "initial": (initial2, initial3),
            "history": (history2, history3)}[kind][dim - 2]


def solve(problem):
    s = Solver(problem, pin_multiplier_ends=True)
    return s, s.run(SolverOptions(dt=1e-3, t_end=2e-3, linear_solver="superlu"))


@pytest.mark.parametrize("data", ["initial", "history"])
@pytest.mark.parametrize("dim", [2, 3])
def test_x_form_gives_the_split_form_solution(dim, data):
    """Dirichlet values, tractions (a vector and a stress), body forces, ``initial`` or
    ``history`` and ``iota_value`` (the multiplier pinned at the interface ends), written
    once for both dimensions in the x form: the same solution, bit for bit, as the same
    functions in the split form, in 2D and in 3D; the data reach the solution (nonzero
    initial state, iota pinned to ``iota_value``)."""
    sx, rx = solve(build(dim, data))
    ss, rs = solve(build(dim, data, split=True))
    assert sx.layout.size == ss.layout.size
    for a, b in zip(rx.states + rx.solid_velocities, rs.states + rs.solid_velocities,
                    strict=True):
        assert np.array_equal(a, b)
    assert rx.stats.newton_iterations == rs.stats.newton_iterations
    L_ = sx.layout
    assert np.abs(rx.states[0][L_.slice(L_.DISPLACEMENT)]).max() > 0    # initial data
    pinned = np.unique(np.concatenate([d for d, *_ in sx.constraints._iota_fixed]))
    assert pinned.size and np.allclose(rx.states[-1][pinned], 15.0 + 100.0 * rx.times[-1])


def test_the_form_is_read_from_the_signature():
    """x form: the x form's positional arguments; split form: the split form's (``*args``
    included: what such callables meant before) or a second coordinate named ``Y``, in 2D
    and 3D; marks override the signature; anything else is refused."""
    form = callbacks.form_of
    for dim in (2, 3):
        assert form(lambda x, t, k: 0, "value", dim) == "x"
        assert form(lambda x, t, k=None: 0, "value", dim) == "x"
        assert form(lambda key, x, w: 0, "initial", dim) == "x"
        assert form(lambda key, x, w, t: 0, "history", dim) == "x"
        assert form(lambda *a: 0, "value", dim) == "split"
        assert form(callbacks.x_form(lambda *a: 0), "value", dim) == "x"
        assert form(callbacks.split_form(lambda x, t, k: 0), "value", dim) == "split"
    assert form(lambda X, Y, t, k: 0, "value", 2) == "split"
    assert form(lambda X, Y, Z, t, k: 0, "value", 3) == "split"
    assert form(lambda key, X, Y, w: 0, "initial", 2) == "split"
    assert form(lambda key, X, Y, Z, w, t: 0, "history", 3) == "split"
    # a split-form callback a parameter short stays one (its call fails as before)
    assert form(lambda X, Y, t: 0, "value", 2) == "split"
    assert form(lambda key, X, y, where: 0, "history", 3) == "split"
    assert form(lambda X, Y, t, k: 0, "value", 3) == "split"   # 2D on a 3D mesh: as before
    with pytest.raises(callbacks.CallbackFormError, match="neither 3 .* nor 5"):
        form(lambda a, b, c, d: 0, "value", 3)
    with pytest.raises(callbacks.CallbackFormError, match="neither"):
        form(lambda x, t: 0, "value", 2)


@pytest.mark.parametrize("where,build_it", [
    ("Dirichlet value of 'u' on 'top'",
     lambda mesh, bad: dict(dirichlet=[Dirichlet("u", ("bottom",), 0.0),
                                       Dirichlet("u", ("top",), bad, component=1)])),
    ("body_force_fluid in subdomain 'A'", lambda mesh, bad: dict(body_force_fluid=bad)),
    ("initial value of 'u_s'", lambda mesh, bad: dict(initial=bad)),
])
def test_a_callback_of_neither_form_is_refused_naming_it(where, build_it):
    """A callback that takes neither form (here two arguments) is refused by the checks
    before anything is solved, naming the callback and both signatures."""
    mesh = stacked_rectangles(n=2)
    mats = {"A": Material(), "B": Material()}
    pb = Problem(mesh, mats, {"S": InterfaceSpec("A", "B", 0.0)},
                 **build_it(mesh, lambda a, b: 0.0))
    with pytest.raises(ValueError, match=rf"^{where}: the callback .* takes neither .* "
                                         r"\(x the coordinates, an array \(2, n\)"):
        pb.check()


# -- the twins -----------------------------------------------------------------------------
def wave2(X):
    return L + 2e-3 * np.sin(2 * np.pi * X / L)


def wave3(X, Z):
    return L + 1e-3 * np.sin(np.pi * X / L) * np.cos(np.pi * Z / L)


@pytest.mark.parametrize("order", [1, 2])
def test_one_bend_interfaces_for_both_dimensions(order):
    """``bend_interfaces`` bends triangles and tetrahedra alike (graphs of the coordinates
    other than Y); ``bend_interfaces_3d`` is the same function on tetrahedra."""
    flat = stacked_boxes(n=2)
    m3 = bend_interfaces(flat, (0, L, 2 * L), [wave3], order=order)
    assert np.array_equal(m3.doflocs, bend_interfaces_3d(flat, (0, L, 2 * L), [wave3],
                                                         order=order).doflocs)
    on = np.unique(m3.facets[:, m3.boundaries["S"]])
    assert np.abs(m3.p[1, on] - wave3(m3.p[0, on], m3.p[2, on])).max() < 1e-17
    m2 = bend_interfaces(stacked_rectangles(n=4), (0, L, 2 * L), [wave2], order=order)
    on = np.unique(m2.facets[:, m2.boundaries["S"]])
    assert np.abs(m2.p[1, on] - wave2(m2.p[0, on])).max() < 1e-17


def test_folding_curved_triangles_are_refused_by_bend_interfaces():
    """As in 3D, a 2D graph too steep for the quadratic elements is refused where the mesh
    is bent, naming the folded elements."""
    with pytest.raises(ValueError, match="bend_interfaces: .* curved element.* fold"):
        bend_interfaces(stacked_rectangles(n=2), (0, L, 2 * L),
                        [lambda X: L + 0.9 * L * np.sin(6 * np.pi * X / L)], order=2)


@pytest.mark.parametrize("dim", [2, 3])
def test_the_inclusion_conditions_are_written_once(dim):
    """``problem_on`` puts the inclusion study's conditions on a mesh of either dimension:
    the pins of :data:`PINS` (the rigid motions left in 2D and 3D) on the bottom facets
    nearest their points, then the same top and bottom conditions."""
    from skporo.studies.inclusion import PINS, problem_on

    mesh = stacked_rectangles(y=(0, L / 2, L), n=4) if dim == 2 else \
        stacked_boxes(y=(0, L / 2, L), n=4)
    pb = problem_on(mesh, 1e2)
    pb.check()
    got = [(d.field, d.tags, d.component) for d in pb.dirichlet]
    pins = [("u", (tag,), c) for tag, (_, comps) in PINS[dim].items() for c in comps]
    assert got == [("u", ("bottom",), 1), ("u", ("top",), 1), *pins,
                   ("v", ("bottom",), 1), ("v", ("top",), 1)]
    for tag, (point, _) in PINS[dim].items():
        f = pb.mesh.boundaries[tag]
        mid = pb.mesh.p[:, pb.mesh.facets[:, f]].mean(axis=1)
        assert f.size == 1 and np.all(np.abs(np.delete(mid, 1, axis=0)[:, 0] - point)
                                      <= 0.5 * L / 4 + 1e-15)


def test_point_location_lives_in_fem_and_stays_importable_from_probe():
    """Point location and interface crossings are mesh geometry (``skporo.fem.locate``);
    ``skporo.post.probe`` keeps the names (the run file checks use
    ``skporo.post.probe.locate``)."""
    import skporo.fem.locate as loc
    import skporo.post.probe as probe

    for name in ("locate", "interface_crossings", "on_facets", "bases", "TOL"):
        assert getattr(probe, name) is getattr(loc, name), name
