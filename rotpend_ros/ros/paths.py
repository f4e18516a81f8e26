"""Where the package finds its files: the source checkout, else the install share."""
from __future__ import annotations

from pathlib import Path

#: the source checkout holding this package (config/, firmware/; what ``python -m`` children
#: import without an install tree)
SOURCE_ROOT = Path(__file__).resolve().parents[2]


def config_file(name: str) -> Path:
    """``config/<name>`` of the source checkout, or of the installed package (colcon)."""
    source = SOURCE_ROOT / 'config' / name
    if source.exists():
        return source
    from ament_index_python.packages import (PackageNotFoundError,
                                             get_package_share_directory)
    try:
        return Path(get_package_share_directory('rotpend_ros')) / 'config' / name
    except PackageNotFoundError:
        return source  # let the caller report the missing file by its source path
