"""Constants of the emitted runtime that the Python side models too (here, not in
``emit``, so that a warm process reads them without importing the emitter)."""

#: the cell list's budget, cells per particle and extra (``l2c_cells_build``;
#: ``run.precision`` models the same grid): a periodic box's cells tile the whole box,
#: and a rank's part of it (locals and ghosts at 2 ranks) wants 2.5 cells a particle
#: at a third of a reach wide
CELL_BUDGET = (8, 16)
