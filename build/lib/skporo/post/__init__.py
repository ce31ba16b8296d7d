"""After a solve: snapshots, error norms and interface jumps (:mod:`.results`), energy and
dissipation (:mod:`.energy`), ParaView time series (:mod:`.series`: PVD + quadratic VTU),
values at points and along lines (:mod:`.probe`), vertex VTU output (:mod:`.output`),
convergence figures (:mod:`.figures`) and observed rates (:mod:`.rates`)."""
