"""All file input and output of vaserender: genotype files, records, atomic writes.

Every writer goes through :func:`atomic_path` or :func:`atomic_dir`, so a failure
never leaves a partial file behind nor destroys a previous output.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import shutil
import tempfile
from importlib.resources import as_file
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Iterator, Mapping

import numpy as np

from vaserender.errors import GenotypeError, InputError
from vaserender.core.genotype import Genotypes, from_records
from vaserender.resources import standardisation_file, standardisation_versions

if TYPE_CHECKING:
    from vaserender.core.scores import Standardisation, Weights


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success."""
    path = Path(path)
    _make_folder(path.parent)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as err:
        raise _renamed(err, path) from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        if tmp_path.exists():
            os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; outputs are ordinary files
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def _make_folder(folder: Path) -> None:
    """``mkdir -p folder``; a file in the way is reported as "Not a directory", not "File exists"."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), str(folder)) from None


def _renamed(err: OSError, path: str | os.PathLike) -> OSError:
    """The same failure (errno, cause) reported for ``path`` rather than a temporary name beside it."""
    return OSError(err.errno, err.strerror, str(path))


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; on success it replaces ``path`` whole."""
    path = Path(path)
    _make_folder(path.parent)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    except OSError as err:
        raise _renamed(err, path) from None
    try:
        yield tmp
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700
        if path.exists():
            old = path.with_name(f".{path.name}.old")
            if old.exists():
                shutil.rmtree(old)
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old)
        else:
            os.replace(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)


def write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_json(path: str | os.PathLike, obj: Any) -> None:
    write_text(path, json.dumps(to_jsonable(obj), indent=2, sort_keys=False, allow_nan=False) + "\n")


def to_jsonable(obj: Any) -> Any:
    """Convert NumPy scalars and arrays inside ``obj`` to plain JSON values."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        value = float(obj)
        if not math.isfinite(value):
            raise ValueError(f"refusing to write a non-finite number ({value})")
        return value
    return obj


def write_records(path: str | os.PathLike, records: Iterable[Mapping[str, Any]]) -> None:
    """Write records as JSONL, or as Parquet when the name ends in ``.parquet``."""
    path = Path(path)
    records = [to_jsonable(r) for r in records]
    with atomic_path(path) as tmp:
        if path.suffix == ".parquet":
            import pyarrow as pa
            import pyarrow.parquet as pq

            pq.write_table(pa.Table.from_pylist(records), tmp)
        else:
            with open(tmp, "w", encoding="utf-8") as f:
                for rec in records:
                    f.write(json.dumps(rec, allow_nan=False) + "\n")


def read_records(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Read a JSONL or Parquet file of records; errors name the file and line."""
    path = Path(path)
    if not path.is_file():
        raise InputError("no such file", file=path)
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        try:
            return pq.read_table(path).to_pylist()
        except Exception as err:  # pyarrow raises several types for a bad file
            raise InputError(f"not a readable Parquet file ({err})", file=path) from None
    records = []
    try:
        with open(path, encoding="utf-8") as f:
            for number, line in enumerate(f, start=1):
                if not line.strip():
                    continue
                try:
                    rec = json.loads(line, parse_constant=_reject_constant)
                except (json.JSONDecodeError, ValueError) as err:
                    raise InputError(f"not valid JSON ({err})", file=path, line=number) from None
                if not isinstance(rec, dict):
                    raise InputError("expected a JSON object", file=path, line=number)
                rec["__line__"] = number
                records.append(rec)
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text file", file=path) from None
    return records


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number")


def read_genotypes(path: str | os.PathLike) -> tuple[list[str], Genotypes]:
    """Read a genotype file (JSONL or Parquet) into ids and a validated batch.

    Each record needs ``x`` (5 finite numbers) and ``breaks`` (3 integers); ``id`` is
    kept when given (a non-empty string, unique in the file), else the content id.
    """
    records = read_records(path)
    if not records:
        raise InputError("holds no genotypes", file=path)
    lines = [rec.pop("__line__", i + 1) for i, rec in enumerate(records)]
    try:
        genotypes = from_records(records)
    except GenotypeError as err:
        raise err.at(file=path, line=None if err.index is None else lines[err.index]) from None
    ids = genotypes.ids()
    seen: dict[str, int] = {}
    for i, rec in enumerate(records):
        if "id" in rec:
            gid = rec["id"]
            if not isinstance(gid, str) or not gid.strip():
                raise InputError("must be a non-empty string", file=path, line=lines[i], field="id")
            ids[i] = gid
        if ids[i] in seen:
            raise InputError(f"{ids[i]!r} repeats line {seen[ids[i]]}", file=path, line=lines[i], field="id")
        seen[ids[i]] = lines[i]
    return ids, genotypes


def read_json(path: str | os.PathLike) -> Any:
    """Parse a JSON file; errors name the file and the position."""
    path = Path(path)
    if not path.is_file():
        raise InputError("no such file", file=path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text file", file=path) from None
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except ValueError as err:  # json.JSONDecodeError, or a NaN/Infinity constant
        raise InputError(f"not valid JSON ({err})", file=path) from None


def load_weights(spec: str) -> "Weights":
    """A weight preset by name (``first``, ``final``) or a JSON weights file."""
    from vaserender.core.scores import PRESETS, WeightsError, weights_from_mapping

    if spec in PRESETS:
        return PRESETS[spec]
    path = Path(spec)
    if not path.suffix and not path.exists():
        raise InputError(f"unknown weights {spec!r}: use {', '.join(PRESETS)} or a JSON file")
    try:
        return weights_from_mapping(read_json(path), name=str(path))
    except WeightsError as err:
        raise err.at(file=path) from None


#: The version of the shipped standardisation table used by default (see ``vaserender calibrate``).
STANDARDISATION_VERSION = 2
#: The default shipped table, ``vaserender/resources/standardisation-v{STANDARDISATION_VERSION}.json``.
STANDARDISATION_FILE = standardisation_file(STANDARDISATION_VERSION)


def load_standardisation(source: int | str | os.PathLike | None = None) -> "Standardisation":
    """A standardisation table: the shipped one of version ``source`` (an int), a JSON file
    at path ``source``, or the default shipped version when ``source`` is None."""
    from vaserender.core.scores import WeightsError, standardisation_from_mapping

    if source is None:
        source = STANDARDISATION_VERSION
    if isinstance(source, int):
        table = standardisation_file(source)
        if not table.is_file():
            known = ", ".join(map(str, standardisation_versions())) or "none"
            raise InputError(f"no shipped standardisation table of version {source} (shipped: {known})")
        with as_file(table) as path:
            data, name = read_json(path), str(path)
    else:
        data, name = read_json(source), str(source)
    try:
        return standardisation_from_mapping(data, name=name)
    except WeightsError as err:
        raise InputError(str(err)) from None


def software_versions() -> dict[str, str]:
    """Versions of vaserender, Python and the libraries that shape its outputs."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    out = {"vaserender": _own_version(), "python": platform.python_version()}
    for name in ("numpy", "scipy", "trimesh", "mitsuba", "drjit", "pillow", "OpenEXR"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            pass
    return out


def _own_version() -> str:
    from vaserender import __version__

    return __version__


@contextlib.contextmanager
def staged_files(folder: str | os.PathLike) -> Iterator[Path]:
    """Yield a hidden staging folder beside ``folder``; on success move its files into ``folder``.

    Files already in ``folder`` with other names are left alone; on failure nothing
    of the staged output remains.
    """
    folder = Path(folder)
    _make_folder(folder.parent)
    try:
        stage = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".tmp", dir=folder.parent))
    except OSError as err:
        raise _renamed(err, folder) from None
    try:
        yield stage
        folder.mkdir(exist_ok=True)
        for item in sorted(stage.iterdir()):
            os.replace(item, folder / item.name)
    finally:
        if stage.exists():
            shutil.rmtree(stage)
