"""From FE snapshots to a reduced model, offline: snapshots, POD, the empirical cubature
(NNLS), the Galerkin reductor, its settings and its file."""
