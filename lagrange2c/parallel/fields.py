"""What each stage reads of a ghost particle: the analysis lives with the C it
describes (:mod:`lagrange2c.emit.ghosts`, which also writes it into ``NAME.h`` as
macro lists); this runner reads it from here."""

from lagrange2c.emit.ghosts import GhostFields, ghost_fields, header_lists

__all__ = ["GhostFields", "ghost_fields", "header_lists"]
