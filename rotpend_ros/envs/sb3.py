"""A stable-baselines3 model file (``model.save(path)``, a .zip) as a policy: observation ->
action, deterministic (optional dependency: ``pip install -r requirements-sb3.txt``).

The algorithm is the one the file names (its policy class's module, e.g.
``stable_baselines3.sac.policies`` -> SAC).  The policy is picklable by its path, so a study's
worker processes each load the model on their first call.
"""
from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from rotpend_ros.core.control.policy import PolicyError


def algorithm_of(path: str | Path) -> str:
    """The stable-baselines3 algorithm class a model file was saved from (``SAC``, ``PPO`` ...).

    Raises
    ------
    PolicyError
        Not a stable-baselines3 model file (naming what is missing).
    """
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read('data'))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as err:
        raise PolicyError(f'policy {path}: not a stable-baselines3 model file ({err})') from None
    module = str(data.get('policy_class', {}).get('__module__', ''))
    parts = module.split('.')
    if len(parts) < 2 or parts[0] != 'stable_baselines3':
        raise PolicyError(f"policy {path}: its 'policy_class' names no stable-baselines3 "
                          f'algorithm ({module!r})')
    return parts[1].upper()


def load_model(path: str | Path) -> Any:
    """The model of a stable-baselines3 file, on the CPU.

    Raises
    ------
    PolicyError
        stable-baselines3 is not installed, or the file is no model of its algorithms.
    """
    algorithm = algorithm_of(path)
    try:
        import stable_baselines3
    except ImportError:
        raise PolicyError(f'policy {path}: a stable-baselines3 model, and stable-baselines3 '
                          'is not installed (optional: pip install -r requirements-sb3.txt)'
                          ) from None
    kind = getattr(stable_baselines3, algorithm, None)
    if kind is None:
        raise PolicyError(f'policy {path}: stable-baselines3 has no algorithm {algorithm}')
    return kind.load(str(path), device='cpu')


class SB3Policy:
    """A stable-baselines3 model file as ``policy(observation) -> action`` (deterministic).

    Counted as a balance policy (``task``): what the training example makes.
    """

    task = 'balance'

    def __init__(self, path: str | Path) -> None:
        self.path = str(path)
        self._model: Any = None

    def check(self) -> 'SB3Policy':
        """Load the model now (an error before any worker starts); returns self."""
        self._model = load_model(self.path)
        return self

    def __getstate__(self) -> dict[str, Any]:
        return {'path': self.path}  # the model is loaded again in each process

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.path, self._model = state['path'], None

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        if self._model is None:
            self._model = load_model(self.path)
        action, _ = self._model.predict(observation, deterministic=True)
        return np.asarray(action, dtype=float)
