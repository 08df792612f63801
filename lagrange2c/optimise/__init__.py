"""Passes over the derived equations: fusion, CSE and constant folding."""
