"""Distributed runs on MPI (mpi4py, the optional extra ``pip install '.[mpi]'``).

``mpiexec -n P lagrange2c run SCENE`` runs a scene on P ranks: a Hilbert-curve
domain decomposition weighted by measured cost (:mod:`.curve`), ghost particles
within kernel reach of each domain (:mod:`.halo`), the C's cell list over both and
its two stages with the exchange of what the force stage reads of ghosts between
them (:mod:`.fields`, :mod:`.stages`), migration every step and the global time step
by reduction (:mod:`.integrator`), snapshots and summary.json through rank 0
(:mod:`.runner`).  Nothing here imports mpi4py until a run asks for it.
"""
