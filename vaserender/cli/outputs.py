"""Output checks and writes that several commands share (before any work, and all-or-nothing)."""

from __future__ import annotations

import os
from pathlib import Path

from vaserender.cli.common import UsageError


def check_output(path: Path) -> None:
    """Refuse an output that is a folder or not a table file, before anything runs."""
    if path.exists() and path.is_dir():
        raise UsageError(f"{path}: is a folder; give a file name")
    if path.suffix not in (".jsonl", ".json", ".parquet", ".ndjson"):
        raise UsageError(f"{path}: output must end in .jsonl or .parquet")


def check_png(path: Path | None, option: str, output: Path) -> None:
    """Refuse a picture ``option`` that is not a PNG or is the table output itself."""
    if path is None:
        return
    if path.suffix.lower() != ".png":
        raise UsageError(f"{option} {path}: must end in .png")
    if path.resolve() == output.resolve():
        raise UsageError(f"{option} {path}: is the same file as the output")


def run_record_path(output: Path) -> Path:
    """``outputs/evolved.jsonl`` -> ``outputs/evolved.run.json``."""
    return output.with_name(output.name.rsplit(".", 1)[0] + ".run.json")


def write_rows_and_picture(output: Path, rows: list, image, picture: Path | None) -> None:
    """Write the rows and, when there is one, the picture (a PIL image): both files appear or neither."""
    from vaserender import io

    if image is None:
        io.write_records(output, rows)
        return
    with io.atomic_path(picture) as tmp:
        image.save(tmp, format="PNG")
        io.write_records(output, rows)


def check_sheets_folder(folder: Path) -> None:
    """Refuse a ``--sheets`` folder that cannot be made, before minutes or hours of work."""
    ancestor = folder.absolute()
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise UsageError(f"--sheets {folder}: {ancestor} is a file, not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise UsageError(f"--sheets {folder}: {ancestor} is not writable")


def write_sheets(folder: Path, pictures: dict) -> None:
    """Write ``{file name: Pillow image}`` as PNGs into ``folder``, all or nothing."""
    from vaserender import io

    try:
        with io.staged_files(folder) as stage:
            for name, image in pictures.items():
                image.save(stage / name, format="PNG")
    except OSError as err:
        raise UsageError(f"--sheets {folder}: cannot write the contact sheets ({err.strerror or err})") from None
