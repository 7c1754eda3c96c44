"""What the workers left: each done item's sidecar (its files and their checksums)."""

from __future__ import annotations

import json
from pathlib import Path

from vaserender.data.farm import SIDECAR_DIR
from vaserender.io import sha256_file
from vaserender.data.formats import item_files
from vaserender.data.job import Item, JobSpec


def read_sidecars(root: Path) -> dict[int, dict]:
    """Sidecars by item index; an unreadable one is left out (its item is not done)."""
    out = {}
    folder = root / SIDECAR_DIR
    if folder.is_dir():
        for path in sorted(folder.glob("*.json")):
            try:
                data = json.loads(path.read_text(encoding="utf-8"))
                out[int(data["index"])] = data
            except (ValueError, KeyError, OSError):
                continue  # unreadable sidecar: the item is simply not done
    return out


def valid_sidecar(root: Path, item: Item, sidecar: dict, spec: JobSpec) -> bool:
    """The sidecar belongs to this item, lists the files its formats need, and each exists with its checksum."""
    if sidecar.get("vase_id") != item.vase_id or sorted(sidecar.get("files", {})) != sorted(item_files(item, spec.formats)):
        return False
    return all((root / rel).is_file() and sha256_file(root / rel) == digest for rel, digest in sidecar["files"].items())
