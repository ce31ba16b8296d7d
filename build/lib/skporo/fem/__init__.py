"""The finite element engine: spaces and block layout (:mod:`.discretization`), residual
and complex-step Jacobian assembly (:mod:`.assembly`), linear solvers (:mod:`.linsolve`),
tensor helpers on scikit-fem's ``(i, j, ne, nq)`` layout (:mod:`.tensors`) and meshes
(:mod:`.geometry`). Knows nothing of poroelasticity."""
