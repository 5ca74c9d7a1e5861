"""Writing output files all at once: a temporary file beside the target, then a rename."""

from __future__ import annotations

import os


def publish(tmp: str | os.PathLike, path: str | os.PathLike) -> None:
    """Move a finished temporary file into place with the permissions of a new file
    (``tempfile.mkstemp`` makes it 0600, which would keep others from reading the output)."""
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(tmp, 0o666 & ~mask)
    os.replace(tmp, path)
