"""Constants of the emitted runtime that the Python side models too (here, not in
``emit``, so that a warm process reads them without importing the emitter)."""

#: the cell list's budget, cells per particle and extra (``l2c_cells_build``;
#: ``run.precision`` models the same grid): a periodic box's cells tile the whole box,
#: and a rank's part of it (locals and ghosts at 2 ranks) wants 2.5 cells a particle
#: at a third of a reach wide
CELL_BUDGET = (8, 16)

#: The cells of a vector build with fixed h, per dimension: (cell_split, x_split), cells
#: 1/cell_split of the reach wide, along x 1/(cell_split x_split).  The scan's time goes
#: per row of cells (its setup, its last partial block, the branch on its length) as
#: much as per candidate: 3 x 3 rows of cells a reach wide, each narrowed along x to
#: the reach and an eighth (3D: ~340 candidates a particle in 9 rows), took 0.8 of the
#: time of 5 x 5 rows of half-reach cells (~275 in 25 rows); 2D, 3 rows against 7 rows
#: of third-reach cells, 0.85 (docs/vectorisation.md, "After").  Adaptive h keeps the
#: scalar build's cells (codegen.CELL_SPLIT: its layered visits go cell by cell).
CELL_SHAPE = {1: (1, 8), 2: (1, 8), 3: (1, 8)}
