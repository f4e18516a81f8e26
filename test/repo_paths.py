"""Paths of this checkout, anchored at the repository root (never the working directory)."""
import pathlib

REPO = pathlib.Path(__file__).resolve().parents[1]
CONFIG = REPO / 'config'
CORE = REPO / 'rotpend_ros' / 'core'
SHIPPED_CONFIGS = sorted(CONFIG.glob('*.yaml'))
