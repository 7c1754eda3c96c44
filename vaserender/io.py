"""All file input and output of vaserender: genotype files, records, atomic writes.

Every writer goes through :func:`atomic_path` or :func:`atomic_dir`, so a failure
never leaves a partial file behind nor destroys a previous output.
"""

from __future__ import annotations

import contextlib
import errno
import json
import hashlib
import math
import os
import re
import shutil
import tempfile
from importlib.resources import as_file
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Iterator, Mapping

import numpy as np

from vaserender.errors import GenotypeError, InputError, PathEscapeError, UnsafeIdError
from vaserender.core.genotype import Genotypes, from_records
from vaserender.render.output import check_vase_id
from vaserender.resources import standardisation_file, standardisation_versions

if TYPE_CHECKING:
    from vaserender.core.scores import Standardisation, Weights


#: ``errno`` values of a write that are the output folder's fault, not the data's: a full disk, a
#: quota, a file size limit, a read-only or forbidden folder. Every later write would meet them too.
FOLDER_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES, errno.EPERM})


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
        try:
            yield tmp_path
            if tmp_path.exists():
                os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; outputs are ordinary files
                fsync_file(tmp_path)
            os.replace(tmp_path, path)
        except OSError as err:
            raise relocated_error(err, tmp_path, path) from None
        fsync_dir(path.parent)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def fsync_file(path: str | os.PathLike) -> None:
    """Flush a file's bytes to the disk (so a rename that follows never exposes an empty file)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_dir(folder: str | os.PathLike) -> None:
    """Flush a folder's entries (the names renamed or created in it) to the disk."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return  # a platform that cannot open folders (Windows) has nothing to flush
    try:
        os.fsync(fd)
    except OSError as err:
        if err.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EBADF):
            raise
    finally:
        os.close(fd)


def fsync_tree(folder: str | os.PathLike) -> None:
    """:func:`fsync_file` every file under ``folder`` and :func:`fsync_dir` every folder, ``folder`` included."""
    for dirpath, _, filenames in os.walk(folder):
        for name in filenames:
            fsync_file(os.path.join(dirpath, name))
        fsync_dir(dirpath)


def inside(root: str | os.PathLike, relative: str | os.PathLike) -> Path:
    """``root / relative``, once it is certain to resolve inside ``root`` (no ``..``, no absolute
    path, no symlink leading out); raises :class:`~vaserender.errors.PathEscapeError` otherwise."""
    root, rel = Path(root), str(relative)
    if "\0" in rel or not rel or Path(rel).is_absolute():
        raise PathEscapeError(f"{rel!r} does not name a file inside {root}")
    target = root / rel
    resolved, base = target.resolve(), root.resolve()
    if resolved == base or not resolved.is_relative_to(base):
        raise PathEscapeError(f"{rel!r} does not name a file inside {root}")
    return target


def _make_folder(folder: Path) -> None:
    """``mkdir -p folder``; a file in the way is reported as "Not a directory", not "File exists"."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), str(folder)) from None


def _renamed(err: OSError, path: str | os.PathLike) -> OSError:
    """The same failure (errno, cause) reported for ``path`` rather than a temporary name beside it."""
    return OSError(err.errno, err.strerror, str(path))


def relocated_error(err: OSError, tmp: Path, path: Path) -> OSError:
    """``err`` naming the output rather than its temporary stand-in ``tmp`` (a file or a
    folder): ``path`` (or the file under it) for a failure inside ``tmp`` or with no file
    name (a write into an open file, as on a full disk); ``err`` itself when it names another file."""
    if isinstance(err.filename, (str, os.PathLike)):
        name = Path(err.filename)
        if name != tmp and not name.is_relative_to(tmp):
            return err
        bare = OSError(err.errno, err.strerror) if err.errno is not None else OSError(str(err))
        return os_error_at(bare, path / name.relative_to(tmp))
    return os_error_at(err, path)


def os_error_at(err: OSError, path: str | os.PathLike) -> OSError:
    """The same failure (errno, cause) naming ``path`` when ``err`` names no file, as a write into
    an open file does. A library's cause that quotes an errno (pyarrow's ``"Error writing bytes
    to file. Detail: [errno 28] No space left on device"``) becomes that errno's own words."""
    if err.filename is not None:
        return err
    text = err.strerror or str(err)
    found = re.search(r"\[errno (\d+)\]", text, flags=re.IGNORECASE)
    code = err.errno if err.errno is not None else int(found[1]) if found else errno.EIO
    return OSError(code, os.strerror(code) if found else text, str(path))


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
        try:
            yield tmp
            os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700
            fsync_tree(tmp)
        except OSError as err:
            raise relocated_error(err, tmp, path) from None
        if path.exists():
            old = path.with_name(f".{path.name}.old")
            if old.exists():
                shutil.rmtree(old)
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old)
        else:
            os.replace(tmp, path)
        fsync_dir(path.parent)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)


def sha256_file(path: str | os.PathLike) -> str:
    """SHA-256 (hex) of a file's bytes, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` in place (for files inside a staging folder, which is
    renamed whole); a failure names ``path``, even one inside the open file."""
    try:
        Path(path).write_bytes(data)
    except OSError as err:
        raise os_error_at(err, path) from None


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

            try:
                table = pa.Table.from_pylist(records)
            except (pa.ArrowInvalid, pa.ArrowTypeError) as err:
                raise InputError(f"cannot be written as Parquet: {_mixed_field(records) or err}", file=path) from None
            pq.write_table(table, tmp)
        else:
            with open(tmp, "w", encoding="utf-8") as f:
                for rec in records:
                    f.write(json.dumps(rec, allow_nan=False) + "\n")


def _mixed_field(records: list[Mapping[str, Any]]) -> str | None:
    """``"field 'extra' holds int and str values"`` for the first field whose values differ in type."""
    types: dict[str, set[str]] = {}
    for rec in records:
        for key, value in rec.items():
            if value is not None:
                types.setdefault(key, set()).add("number" if isinstance(value, (int, float)) and not isinstance(
                    value, bool) else type(value).__name__)
    for key, names in types.items():
        if len(names) > 1:
            return f"field {key!r} holds {' and '.join(sorted(names))} values"
    return None


def read_records(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Read a JSONL or Parquet file of records; errors name the file, line and field.

    JSON numbers are bounded when parsed (see :func:`parse_json`); a UTF-8 byte-order
    mark at the start is ignored, as in every text file vaserender reads.
    """
    path = Path(path)
    _check_readable(path)
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        try:
            return pq.read_table(path).to_pylist()
        except Exception as err:  # pyarrow raises several types for a bad file
            raise InputError(f"not a readable Parquet file ({err})", file=path) from None
    records = []
    try:
        with open(path, encoding="utf-8-sig") as f:
            for number, line in enumerate(f, start=1):
                if not line.strip():
                    continue
                try:
                    rec = parse_json(line)
                except ValueError as err:
                    raise InputError(f"not valid JSON ({err})", file=path, line=number) from None
                except InputError as err:
                    raise err.at(file=path, line=number) from None
                if not isinstance(rec, dict):
                    raise InputError("expected a JSON object", file=path, line=number)
                rec["__line__"] = number
                records.append(rec)
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text file", file=path) from None
    return records


def _check_readable(path: Path) -> None:
    if path.is_dir():
        raise InputError("is a directory, not a file", file=path)
    if not path.is_file():
        raise InputError("no such file", file=path)


#: Largest magnitude of an integer read from JSON: every one fits an int64 column or a seed.
MAX_JSON_INT = 2**63 - 1


class _Unusable:
    """Stands, while parsing, for a JSON number that cannot be used; reported with its field."""

    def __init__(self, problem: str):
        self.problem = problem


def _int_hook(text: str) -> int | _Unusable:
    short = text if len(text) <= 24 else text[:20] + "..."
    if len(text.lstrip("-")) > 19 or abs(int(text)) > MAX_JSON_INT:
        return _Unusable(f"= {short} is out of range (at most 2**63 - 1 in magnitude)")
    return int(text)


def _float_hook(text: str) -> float | _Unusable:
    value = float(text)
    if not math.isfinite(value):
        short = text if len(text) <= 24 else text[:20] + "..."
        return _Unusable(f"= {short} is out of range of a float")
    return value


def _constant_hook(name: str) -> _Unusable:
    return _Unusable(f"= {name} is not a number")


def _pairs_hook(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise InputError("appears twice in one object", field=key)
        out[key] = value
    return out


def _first_unusable(value: Any, field: str) -> tuple[str, _Unusable] | None:
    if isinstance(value, _Unusable):
        return field, value
    children = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, child in children:
        name = f"{field}[{key}]" if isinstance(key, int) else (f"{field}.{key}" if field else str(key))
        found = _first_unusable(child, name)
        if found is not None:
            return found
    return None


def parse_json(text: str) -> Any:
    """Parse JSON text, refusing what no vaserender input needs.

    NaN and Infinity, integers beyond :data:`MAX_JSON_INT`, floats beyond the float
    range and a key repeated in one object raise :class:`InputError` naming the field
    (``"x[2]"``, ``"weights.balance"``); malformed JSON raises ``ValueError``.
    """
    try:
        value = json.loads(text, parse_int=_int_hook, parse_float=_float_hook, parse_constant=_constant_hook,
                           object_pairs_hook=_pairs_hook)
        found = _first_unusable(value, "")
    except RecursionError:
        raise ValueError("nested too deeply") from None
    if found is not None:
        field, bad = found
        raise InputError(bad.problem, field=field or None)
    return value


def read_genotypes(path: str | os.PathLike, *, file_names: bool = False) -> tuple[list[str], Genotypes]:
    """Read a genotype file (JSONL or Parquet) into ids and a validated batch.

    Each record needs ``x`` (5 finite numbers) and ``breaks`` (3 integers); ``id`` is
    kept when given (a non-empty string, unique in the file), else the content id.
    With ``file_names`` (the ids will name files), every id must also be a safe file
    stem (:func:`~vaserender.render.output.check_vase_id`) and no two may differ only in
    case, since they would share a file on a case-insensitive file system.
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
    folded: dict[str, tuple[str, int]] = {}
    for i, rec in enumerate(records):
        if "id" in rec:
            gid = rec["id"]
            if not isinstance(gid, str) or not gid.strip():
                raise InputError("must be a non-empty string", file=path, line=lines[i], field="id")
            ids[i] = gid
        if ids[i] in seen:
            raise InputError(f"{ids[i]!r} repeats line {seen[ids[i]]}", file=path, line=lines[i], field="id")
        seen[ids[i]] = lines[i]
        if file_names:
            try:
                check_vase_id(ids[i])
            except UnsafeIdError as err:
                raise UnsafeIdError(err.problem, file=path, line=lines[i], field="id") from None
            other = folded.setdefault(ids[i].casefold(), (ids[i], lines[i]))
            if other[0] != ids[i]:
                raise UnsafeIdError(f"{ids[i]!r} differs from {other[0]!r} (line {other[1]}) only in case; "
                                    "they would share a file on a case-insensitive file system",
                                    file=path, line=lines[i], field="id")
    return ids, genotypes


def read_json(path: str | os.PathLike) -> Any:
    """Parse a JSON file (see :func:`parse_json`); errors name the file, the position or the field."""
    path = Path(path)
    _check_readable(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text file", file=path) from None
    try:
        return parse_json(text)
    except ValueError as err:
        raise InputError(f"not valid JSON ({err})", file=path) from None
    except InputError as err:
        raise err.at(file=path) from None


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
def staged_files(folder: str | os.PathLike, *, within: bool = False) -> Iterator[Path]:
    """Yield a hidden staging folder beside ``folder`` (``within``: inside it); on success move
    its files into ``folder``.

    Files already in ``folder`` with other names are left alone; on failure nothing
    of the staged output remains (nor ``folder``, when it was made for the stage).
    """
    folder = Path(folder)
    made = not folder.exists()
    _make_folder(folder if within else folder.parent)
    if folder.is_dir() and not os.access(folder, os.W_OK | os.X_OK):  # found now, not after the work
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(folder))
    try:
        stage = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".tmp", dir=folder if within else folder.parent))
    except OSError as err:
        raise _renamed(err, folder) from None
    moved = False
    try:
        try:
            yield stage
            fsync_tree(stage)
        except OSError as err:
            raise relocated_error(err, stage, folder) from None
        folder.mkdir(exist_ok=True)
        for item in sorted(stage.iterdir()):
            try:
                os.replace(item, folder / item.name)
            except OSError as err:
                raise _renamed(err, folder / item.name) from None
        moved = True
        fsync_dir(folder)
        fsync_dir(folder.parent)
    finally:
        if stage.exists():
            shutil.rmtree(stage)
        if made and within and not moved:
            with contextlib.suppress(OSError):
                folder.rmdir()
