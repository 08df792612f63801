"""Seed section 5: Eulerian fields beside the particles, their variation and meaning."""
