"""The stand's model file: where it is and its SHA-256, without importing MuJoCo.

The sweep's content keys (``store``) and result metadata name the model by its hash;
reading a finished sweep back from its store needs nothing more, so it never pays for
importing MuJoCo (``model`` compiles the file).
"""

from __future__ import annotations

import hashlib
from importlib import resources
from pathlib import Path

MODEL_FILE = "leg_stand.xml"


def model_path() -> Path:
    """Path of the built-in stand model, from the installed package or the source tree."""
    return Path(str(resources.files("adaptive_spring.models").joinpath(MODEL_FILE)))


def model_hash(path: Path | None = None) -> str:
    """SHA-256 of the model file's bytes."""
    return hashlib.sha256(Path(path or model_path()).read_bytes()).hexdigest()
