"""Writing .npz files whose bytes depend on their arrays only.

``np.savez`` stamps every entry with the wall-clock time, so two equal runs give different
files; here every entry carries one fixed date, in a fixed order, so equal runs give equal
bytes (and a test can compare run folders file by file). ``np.load`` reads them as usual.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

FIXED_DATE = (1980, 1, 1, 0, 0, 0)


def write_npz(path: Path, arrays: dict[str, np.ndarray], compress: bool = True) -> None:
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(path, "w", compression=method) as zf:
        for key in arrays:
            info = zipfile.ZipInfo(f"{key}.npy", date_time=FIXED_DATE)
            info.compress_type = method
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(arrays[key]), allow_pickle=False)
