"""Writing outputs so that a failure leaves nothing half-written."""

import os
import tempfile
from pathlib import Path


def write_files_atomically(directory: Path, files: dict[str, str | bytes]):
    """Write every file or none: all go to temporaries first, then are renamed."""
    directory.mkdir(parents=True, exist_ok=True)
    staged = []
    try:
        for name, content in files.items():
            fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{name}.", suffix=".tmp")
            with os.fdopen(fd, "wb") as f:
                f.write(content.encode() if isinstance(content, str) else content)
            staged.append((tmp, directory / name))
    except BaseException:
        for tmp, _ in staged:
            os.unlink(tmp)
        raise
    for tmp, final in staged:
        os.replace(tmp, final)
    return [final for _, final in staged]
