"""The paper's three studies, each a module with ``problem()``, ``run()`` and ``plot()``:
the manufactured-solution verification (:mod:`.verification`), the channel over a porous
layer (:mod:`.channel`, with the analytic solution in :mod:`.channel_analytic`) and the
interface-viscosity inclusion (:mod:`.inclusion`); and Terzaghi's one-dimensional
consolidation (:mod:`.terzaghi`), a test problem for time stepping."""
