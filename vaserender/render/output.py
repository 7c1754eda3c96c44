"""What each image of a vase is called and which seed renders it.

One scheme for every caller (``vaserender render``, the dataset farm, the benchmark):

* a vase is rendered in the orientations :data:`ORIENTATIONS`, upright then inverted;
* the image of the vase at ``index`` in a job with seed ``job_seed`` is rendered with
  ``SeedSequence((job_seed, index)).generate_state(2)[k]``, ``k`` the orientation's
  position in :data:`ORIENTATIONS` (the seeds do not depend on which worker renders
  the vase, nor when, nor on which orientations are asked for);
* its files are named ``<vase_id>_<orientation>`` plus the format's suffix.

A vase id becomes part of a file name, so it must be a safe stem: letters, digits,
``-`` and ``_``, starting with a letter or a digit, at most :data:`MAX_ID_LENGTH`
characters. Anything else is refused, never rewritten: two ids must never share a file.
"""

from __future__ import annotations

import re

import numpy as np

from vaserender.errors import UnsafeIdError

ORIENTATIONS = ("upright", "inverted")
MAX_ID_LENGTH = 128
_SAFE_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]*")


def check_vase_id(vase_id: str) -> str:
    """``vase_id`` itself when it is a safe file stem; raises :class:`UnsafeIdError` otherwise."""
    if not isinstance(vase_id, str) or not _SAFE_ID.fullmatch(vase_id) or len(vase_id) > MAX_ID_LENGTH:
        raise UnsafeIdError(
            f"vase id {vase_id!r} cannot name a file: use letters, digits, '-' and '_' only, starting "
            f"with a letter or a digit, at most {MAX_ID_LENGTH} characters"
        )
    return vase_id


def check_orientation(orientation: str) -> str:
    """``orientation`` itself when it is one of :data:`ORIENTATIONS`; raises ``ValueError`` otherwise."""
    if orientation not in ORIENTATIONS:
        raise ValueError(f"orientation must be one of {', '.join(ORIENTATIONS)}, got {orientation!r}")
    return orientation


def image_name(vase_id: str, orientation: str) -> str:
    """File stem of one image: ``<vase_id>_<orientation>`` (``3fa2c1b07d9e_upright``)."""
    return f"{check_vase_id(vase_id)}_{check_orientation(orientation)}"


def item_seeds(job_seed: int, index: int) -> tuple[int, int]:
    """Render seeds ``(upright, inverted)``, each in ``[0, 2**32)``, of the vase at ``index`` of a job."""
    state = np.random.SeedSequence((job_seed, index)).generate_state(len(ORIENTATIONS))
    return int(state[0]), int(state[1])


def image_seed(job_seed: int, index: int, orientation: str) -> int:
    """Render seed of one image: the entry of :func:`item_seeds` for ``orientation``."""
    return item_seeds(job_seed, index)[ORIENTATIONS.index(check_orientation(orientation))]


__all__ = [
    "MAX_ID_LENGTH",
    "ORIENTATIONS",
    "UnsafeIdError",
    "check_orientation",
    "check_vase_id",
    "image_name",
    "image_seed",
    "item_seeds",
]
