"""Running emitted C: the locked JIT cache and the Python runtime around the module."""
