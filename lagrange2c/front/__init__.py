"""Front end: the TOML spec, the whitelist expression parser and the kernels."""
