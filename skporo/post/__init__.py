"""After a solve: snapshots in their function space (:mod:`.space`: problem,
discretization, layout; no solver), error norms and interface jumps (:mod:`.results`),
energy and dissipation (:mod:`.energy`), ParaView time series written and opened again
(:mod:`.series`, :mod:`.stored`: PVD + quadratic VTU, and the data to rebuild the result
in another process), values at points and along lines (:mod:`.probe`), vertex VTU output
(:mod:`.output`), convergence figures (:mod:`.figures`) and observed rates
(:mod:`.rates`). Nothing here imports :mod:`skporo.solver` or above."""
