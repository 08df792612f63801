"""The shared vocabulary of every stage: model dataclasses, symbols, equations and passes."""
