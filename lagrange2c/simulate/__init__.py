"""Scenes, their integrator driver, snapshots and exact solutions."""
