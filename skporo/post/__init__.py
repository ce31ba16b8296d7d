"""After a solve: snapshots, error norms and interface jumps (:mod:`.results`), energy and
dissipation (:mod:`.energy`), VTU output (:mod:`.output`)."""
