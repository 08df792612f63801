"""Back end: the C printer, the emitted source, build files and the derivation document."""
