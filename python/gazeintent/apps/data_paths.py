"""Where the optional real recordings are found (the research harness's data folder).

They are third-party data used for the real-data evaluation, the fixation validation, tests and
benchmarks; the package never ships them. The folder is, in this order:

1. the one passed explicitly (the ``--data`` option of ``gazeintent eval`` and
   ``gazeintent validate-fixations``),
2. ``$GAZEINTENT_DATA``,
3. ``../shared/data`` beside a source checkout of the repository (how the project's CI is laid
   out; an installed package has no such folder and skips this step).
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["DATA_ENV", "DATA_HELP", "data_dir", "shared_data_dir"]

DATA_ENV = "GAZEINTENT_DATA"
DATA_HELP = (f"folder holding the real recordings (default: ${DATA_ENV}, else ../shared/data beside a "
             "source checkout)")


def _checkout_data() -> Path | None:
    """``<repo>/../shared/data`` when this module runs from a source checkout (python/gazeintent/apps)."""
    repo = Path(__file__).resolve().parents[3]
    if not (repo / "pyproject.toml").is_file():
        return None
    p = repo.parent / "shared" / "data"
    return p if p.is_dir() else None


def data_dir(explicit: str | os.PathLike[str] | None = None) -> Path:
    """The data folder (see the module doc for the order); raises FileNotFoundError naming what
    was tried when none is an existing folder."""
    if explicit is not None:
        p = Path(explicit)
        if not p.is_dir():
            raise FileNotFoundError(f"data folder {p} does not exist")
        return p
    env = os.environ.get(DATA_ENV)
    if env:
        p = Path(env)
        if not p.is_dir():
            raise FileNotFoundError(f"${DATA_ENV}={env} is not a folder")
        return p
    p2 = _checkout_data()
    if p2 is None:
        raise FileNotFoundError(
            f"real recordings not found: pass --data DIR, set ${DATA_ENV}, "
            "or place them in ../shared/data beside a source checkout of the repository"
        )
    return p2


def shared_data_dir() -> Path | None:
    """The data folder, or None when it is absent (for callers that skip, such as the tests)."""
    try:
        return data_dir()
    except FileNotFoundError:
        return None
