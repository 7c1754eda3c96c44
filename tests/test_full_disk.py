"""A full disk under every command that writes: a clean error, nothing partial, the earlier output kept.

Each case runs its command twice in a child process. First without a limit, into a
fresh folder: that gives the output's files and their sizes, and warms every cache
(the child's HOME, its cache folder and bytecode are its own, so nothing outside the
output is written in the second run). Then, over an earlier output of the same names,
with a file size limit (``RLIMIT_FSIZE``, SIGXFSZ ignored so that a write fails with
EFBIG) of half the largest output file: the write fails in the middle of the output.
The command must exit non-zero with one ``Error:`` line naming the output, no
traceback, and leave the folder exactly as it was (a dataset build, which resumes,
may leave whole items but no temporary file, and its resume must give the files of
the clean build).
"""

from __future__ import annotations

import fnmatch
import os
import resource
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from test_bad_inputs import WORKTREE, snapshot, world  # noqa: F401 - world is a fixture

EARLIER = b"an earlier output\n"


@dataclass(frozen=True, kw_only=True)
class DiskCase:
    """One command; in ``args``, ``{d}`` is the case's folder and ``{w}`` the shared world."""

    name: str
    args: tuple[str, ...]
    output: str  # the output (a file, or a folder) under {d}: the error must name it
    resumes: bool = False  # a dataset build: whole items may stay, to be resumed
    earlier: bool = True  # an earlier output of the same file names is written first
    among: str | None = None  # the limit falls among these files (a glob): some are written, one fails and is named


BUILD = ("dataset", "build", "--random", "2", "--quality", "draft", "--size", "32", "--seed", "3", "--quiet")

CASES = [
    DiskCase(name="sample", args=("sample", "-n", "40", "--seed", "1", "-o", "{d}/out/v.jsonl"), output="out/v.jsonl"),
    DiskCase(name="sample-parquet", args=("sample", "-n", "400", "--seed", "1", "-o", "{d}/out/v.parquet"),
             output="out/v.parquet"),
    DiskCase(name="measure", args=("measure", "{w}/good.jsonl", "-o", "{d}/out/m.jsonl"), output="out/m.jsonl"),
    DiskCase(name="evolve", args=("evolve", "--generations", "2", "--population", "6", "--seed", "1",
                                  "-o", "{d}/out/e.jsonl"), output="out/e"),
    DiskCase(name="evolve-map-elites", args=("evolve", "--method", "map-elites", "--iterations", "2", "--emitters", "1",
                                             "--batch-size", "8", "--seed", "1", "-o", "{d}/out/a.jsonl", "--plot",
                                             "{d}/out/a.png"), output="out/a"),
    DiskCase(name="select", args=("select", "{w}/good.jsonl", "--weights", "final", "-k", "2", "-o", "{d}/out/s.jsonl",
                                  "--sheet", "{d}/out/s.png"), output="out/s"),
    DiskCase(name="calibrate", args=("calibrate", "-n", "1000", "-o", "{d}/out/c.json"), output="out/c.json"),
    DiskCase(name="mesh", args=("mesh", "{w}/good.jsonl", "-o", "{d}/out/meshes"), output="out/meshes"),
    DiskCase(name="mesh-some-meshes", args=("mesh", "{w}/good.jsonl", "-o", "{d}/out/meshes"), output="out/meshes",
             among="*.stl"),
    DiskCase(name="mesh-printable", args=("mesh", "{w}/good.jsonl", "--printable", "--segments", "32", "-o",
                                          "{d}/out/solids"), output="out/solids"),
    DiskCase(name="render", args=("render", "{w}/good.jsonl", "--quality", "draft", "--size", "32", "--threads", "1",
                                  "-o", "{d}/out/images"), output="out/images"),
    DiskCase(name="render-some-images", args=("render", "{w}/good.jsonl", "--quality", "draft", "--size", "32",
                                              "--threads", "1", "-o", "{d}/out/images"), output="out/images",
             among="*.png"),
    DiskCase(name="dataset-build", args=(*BUILD, "-o", "{d}/out/ds"), output="out/ds", resumes=True, earlier=False),
    DiskCase(name="dataset-build-images", args=(*BUILD, "-o", "{d}/out/ds"), output="out/ds", resumes=True,
             earlier=False, among="*.png"),
    DiskCase(name="survey-kit", args=("survey", "kit", "{w}/ds", "--trials", "4", "-o", "{d}/out/kit"),
             output="out/kit"),
    DiskCase(name="survey-simulate", args=("survey", "simulate", "--truth", "{w}/truth.csv", "--runs", "2", "-o",
                                           "{d}/out/s.json"), output="out/s.json"),
    DiskCase(name="survey-ingest", args=("survey", "ingest", "{w}/P0.csv", "{w}/P1.csv", "--kit", "{w}/kit", "-o",
                                         "{d}/out/results"), output="out/results"),
    DiskCase(name="weights-fit", args=("weights", "fit", "{w}/results", "-o", "{d}/out/w.json"), output="out/w.json"),
    DiskCase(name="weights-fit-plot", args=("weights", "fit", "{w}/results", "-o", "{d}/out/w.json", "--plot",
                                            "{d}/out/w.png"), output="out/w"),
    DiskCase(name="reproduce", args=("reproduce", "--quick", "-o", "{d}/out/r.json"), output="out/r.json"),
    DiskCase(name="reproduce-sheets", args=("reproduce", "--quick", "--sheets", "{d}/out/sheets"),
             output="out/sheets"),
    DiskCase(name="bench-diversity-sheets", args=("bench", "diversity", "--seeds", "1", "--generations", "2", "-k", "2",
                                                  "--sheets", "{d}/out/sheets"), output="out/sheets"),
]


def file_limit(size: int):
    """A ``preexec_fn``: files of this process and its children cannot grow past ``size`` bytes."""
    def apply() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))
    return apply


def run(case: DiskCase, folder: Path, world: Path, home: Path, *, limit: int | None = None,
        args: tuple[str, ...] | None = None) -> subprocess.CompletedProcess:
    """Run the case's command (or ``args``) in ``folder``, in a child process with its own HOME and caches."""
    argv = [a.replace("{d}", str(folder)).replace("{w}", str(world)) for a in args or case.args]
    env = {**os.environ, "PYTHONPATH": f"{WORKTREE}{os.pathsep}{WORKTREE / 'tests'}", "HOME": str(home),
           "XDG_CACHE_HOME": str(home / ".cache"), "MPLCONFIGDIR": str(home / ".matplotlib"),
           "PYTHONDONTWRITEBYTECODE": "1", "TMPDIR": str(home / "tmp")}
    (home / "tmp").mkdir(parents=True, exist_ok=True)
    return subprocess.run([sys.executable, "-c", "from vaserender.cli import main; main()", *argv],
                          capture_output=True, text=True, env=env, cwd=folder, timeout=900, errors="replace",
                          preexec_fn=None if limit is None else file_limit(limit))


def files_of(folder: Path) -> dict[str, bytes]:
    return {rel: data for rel, data in snapshot(folder).items() if data is not None}


def limit_for(case: DiskCase, made: dict[str, bytes]) -> int:
    """Half the largest output file; with ``among``, one byte below the median size of those files."""
    if case.among is None:
        return max(len(data) for data in made.values()) // 2
    sizes = sorted(len(data) for rel, data in made.items() if fnmatch.fnmatch(rel, case.among))
    assert len(set(sizes)) > 1, "the files to fail among need different sizes"
    return sizes[len(sizes) // 2] - 1


@pytest.fixture(scope="module")
def home(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("home")


def test_every_writing_command_is_covered():
    commands = {" ".join(case.args[:2]) if case.args[0] in ("dataset", "survey", "weights", "bench") else case.args[0]
                for case in CASES}
    assert commands >= {"sample", "measure", "evolve", "select", "calibrate", "mesh", "render", "dataset build",
                        "survey kit", "survey simulate", "survey ingest", "weights fit", "reproduce",
                        "bench diversity"}
    assert len({case.name for case in CASES}) == len(CASES)


@pytest.mark.parametrize("case", CASES, ids=[case.name for case in CASES])
def test_a_full_disk_is_a_clean_error_that_keeps_the_earlier_output(case, world, home, tmp_path):
    clean = tmp_path / "clean"
    clean.mkdir()
    first = run(case, clean, world, home)
    assert first.returncode == 0, first.stderr
    made = {rel: data for rel, data in files_of(clean).items() if rel.startswith("out/")}
    assert made, "the command wrote nothing"
    limit = limit_for(case, made)

    folder = tmp_path / "full"
    folder.mkdir()
    if case.earlier:
        for rel in made:
            (folder / rel).parent.mkdir(parents=True, exist_ok=True)
            (folder / rel).write_bytes(EARLIER)
    before = snapshot(folder)
    proc = run(case, folder, world, home, limit=limit)
    output = proc.stdout + proc.stderr
    errors = [line for line in output.splitlines() if line.startswith("Error:")]
    assert proc.returncode != 0, output
    assert "Traceback" not in output and len(errors) == 1, output
    assert str(folder / case.output) in errors[0], errors[0]
    if case.among is not None:
        assert any(fnmatch.fnmatch(word.rstrip(":;,"), case.among) for word in errors[0].split()), errors[0]

    after = snapshot(folder)
    changed = sorted(rel for rel in before.keys() | after.keys() if before.get(rel, 0) != after.get(rel, 0))
    if not case.resumes:
        assert changed == [], changed
        return
    hidden = {rel for rel in after if Path(rel).name.startswith(".")}
    assert hidden <= set(snapshot(clean)), sorted(hidden)  # the lock, no temporary file
    resumed = run(case, folder, world, home)
    assert resumed.returncode == 0, resumed.stderr
    assert (folder / case.output / "checksums.sha256").read_bytes() == (
        clean / case.output / "checksums.sha256").read_bytes()


def test_a_table_write_on_a_full_disk_names_its_file(tmp_path):
    """pyarrow writes into an open file, whose errors name no file: the table is named."""
    code = """
import sys
from pathlib import Path
from vaserender.data.formats import write_parquet
from vaserender.data.schema import Column, Value
folder = Path(sys.argv[1])
column = Column(name="note", type=Value(dtype="string"), description="filler")
try:
    write_parquet(folder / "big.parquet", [{"note": f"row {i} " * 40} for i in range(4000)], [column], labels="")
except OSError as err:
    print(err.filename)
"""
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, timeout=120,
                          preexec_fn=file_limit(20_000), env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == str(tmp_path / "big.parquet")
