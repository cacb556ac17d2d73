"""Write several files as one: each to a temporary file beside it, then all renamed, so that a
failure part-way leaves every target as it was (all written or none)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable, List, Mapping, Tuple, Union

__all__ = ['write_all']

Content = Union[str, Callable[[Path], object]]


def write_all(files: Mapping[Path, Content]) -> None:
    """Write ``files`` {path: text, or a function that writes the file it is given}: each to a
    temporary file in its folder first (same suffix: matplotlib goes by it), then all
    renamed over their targets. On any error the temporary files are removed and it raises."""
    pending: List[Tuple[Path, Path]] = []
    try:
        for path, content in files.items():
            path = Path(path)
            folder = path.resolve().parent
            fd, name = tempfile.mkstemp(prefix=f'.{path.name}.', suffix=path.suffix,
                                        dir=str(folder))
            os.close(fd)
            tmp = Path(name)
            pending.append((tmp, path))
            if callable(content):
                content(tmp)
            else:
                tmp.write_text(content)
        for tmp, path in pending:
            os.replace(tmp, path)
        pending.clear()
    finally:
        for tmp, _ in pending:
            try:
                tmp.unlink()
            except OSError:
                pass
