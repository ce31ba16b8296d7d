"""The finite element engine: spaces and block layout (:mod:`.discretization`), residual
and complex-step Jacobian assembly (:mod:`.assembly`), linear solvers (:mod:`.linsolve`),
tensor helpers on scikit-fem's ``(i, j, ne, nq)`` layout (:mod:`.tensors`), meshes
(:mod:`.mesh`; :mod:`.geometry` and :mod:`.geometry3d` re-export its names) and point
location in them (:mod:`.locate`). Knows nothing of poroelasticity."""
