"""dataset build under the faults a shared farm meets: hostile names, two writers, late typos,
signals, torn writes, failed items, a Dask cluster that loses its workers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
from click.testing import CliRunner
from farm_doubles import dataset_bytes

from vaserender import io
from vaserender.cli import main
from vaserender.data.build import build, load_spec
from vaserender.data.lock import HOLDER_FILE
from vaserender.data.verify import verify
from vaserender.errors import FarmError, FolderBusy, JobError, PathEscapeError, UnsafeIdError

WORKTREE = Path(__file__).resolve().parents[1]
DOUBLE = "farm_doubles:silhouette_renderer"
GOOD = {"x": [0.1, 0.2, 0.3, 0.4, 0.5], "breaks": [0, 0, 0]}
JOB = {"seed": 3, "quality": "draft", "size": 32}
#: The same job as JOB with 4 random vases, on the command line.
JOB_ARGS = ["--random", "4", "--quality", "draft", "--size", "32", "--seed", "3", "--quiet"]


def spec(tmp_path, count=4, **overrides):
    return load_spec(None, {**JOB, "sources": [{"kind": "random", "count": count}], **overrides}, base=tmp_path)


def env(**extra) -> dict[str, str]:
    """This copy of vaserender and the test doubles, for a child process."""
    return {**os.environ, "PYTHONPATH": f"{WORKTREE}{os.pathsep}{WORKTREE / 'tests'}", **extra}


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def genotype_file(path: Path, ids: list[str]) -> Path:
    lines = [json.dumps({**GOOD, "x": [0.1 * (i + 1), 0.2, 0.3, 0.4, 0.5], "id": gid}) for i, gid in enumerate(ids)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def tree(folder: Path) -> set[str]:
    return {p.relative_to(folder).as_posix() for p in folder.rglob("*")}


# ----------------------------------------------------------------- names are data


@pytest.mark.parametrize("bad", ["../escaped", "/tmp/absolute", "a\0b", "sub/dir", "x" * 200, ".hidden", "a b"])
def test_unsafe_genotype_ids_are_refused_before_anything_is_written(tmp_path, bad):
    before = tree(tmp_path)
    path = genotype_file(tmp_path / "vases.jsonl", ["fine", bad])
    out = tmp_path / "sub" / "ds"
    result = invoke("dataset", "build", "--genotypes", path, "--quality", "draft", "--size", "32", "-o", out)
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert "vases.jsonl, line 2: field 'id'" in result.output and "cannot name a file" in result.output
    assert tree(tmp_path) == before | {"vases.jsonl"}  # nothing inside the output, nothing beside it


def test_ids_that_differ_only_in_case_are_refused(tmp_path):
    path = genotype_file(tmp_path / "vases.jsonl", ["Vase-1", "other", "vase-1"])
    with pytest.raises(UnsafeIdError, match="'vase-1' differs from 'Vase-1' \\(line 1\\) only in case") as err:
        build(load_spec(None, {**JOB, "sources": [{"kind": "file", "path": str(path)}]}, base=tmp_path),
              tmp_path / "ds", base=tmp_path, renderer=DOUBLE, progress=False)
    assert err.value.line == 3 and not (tmp_path / "ds").exists()


def test_every_written_path_must_resolve_inside_its_folder(tmp_path):
    root = tmp_path / "root"
    root.mkdir()
    (root / "link").symlink_to(tmp_path)
    assert io.inside(root, "train/a.png") == root / "train" / "a.png"
    for bad in ("../x.png", "/etc/x.png", "a\0b.png", "link/x.png", "train/../../x.png", "", "."):
        with pytest.raises(PathEscapeError):
            io.inside(root, bad)


# ----------------------------------------------------------------- one writer per folder


BUILD_SCRIPT = textwrap.dedent("""
    import sys
    from pathlib import Path
    from vaserender.data.build import build, load_spec
    from vaserender.cli.common import error_boundary
    out, count = Path(sys.argv[1]), int(sys.argv[2])
    spec = load_spec(None, {"seed": 3, "quality": "draft", "size": 32,
                            "sources": [{"kind": "random", "count": count}]}, base=out.parent)
    with error_boundary("test build"):
        build(spec, out, base=out.parent, renderer="farm_doubles:silhouette_renderer", progress=False)
""")


def start_build(folder: Path, count: int, **extra) -> subprocess.Popen:
    """A build of ``count`` random vases with the stand-in renderer, in its own process group."""
    return subprocess.Popen([sys.executable, "-c", BUILD_SCRIPT, str(folder), str(count)], env=env(**extra),
                            start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_items(folder: Path, count: int, proc: subprocess.Popen) -> None:
    deadline = time.time() + 120
    while len(list((folder / "items").glob("*.json"))) < count:
        assert proc.poll() is None, proc.communicate()
        assert time.time() < deadline
        time.sleep(0.05)


def test_second_build_on_a_folder_fails_at_once_naming_the_holder_then_waits(tmp_path):
    folder = tmp_path / "ds"
    first = start_build(folder, 4, VASERENDER_TEST_SLOW="0.4")
    try:
        wait_for_items(folder, 1, first)
        same = subprocess.run([sys.executable, "-m", "vaserender.cli", "dataset", "build", *JOB_ARGS, "-o", str(folder)],
                              env=env(), capture_output=True, text=True, timeout=120)
        assert same.returncode == 1 and "Traceback" not in same.stderr
        assert f"is being written by pid {first.pid} on host" in same.stderr and "--wait" in same.stderr
        other = subprocess.run([sys.executable, "-m", "vaserender.cli", "dataset", "build", "--random", "3",
                                "--size", "32", "-o", str(folder)], env=env(), capture_output=True, text=True)
        assert other.returncode == 1 and "Traceback" not in other.stderr
        # A waiting copy of the same job starts once the first is done, and finds nothing left to render.
        waited = subprocess.run([sys.executable, "-m", "vaserender.cli", "dataset", "build", *JOB_ARGS, "--wait",
                                 "-o", str(folder)], env=env(), capture_output=True, text=True, timeout=300)
        assert first.wait(timeout=120) == 0
    finally:
        first.kill()
    assert waited.returncode == 0, waited.stderr
    assert "0 rendered, 4 already done" in waited.stdout
    assert verify(folder) == [] and not (folder / HOLDER_FILE).exists()
    assert {r["worker"] for r in map(json.loads, (folder / "ledger.jsonl").read_text().splitlines())} != set()


def test_a_killed_builds_lock_is_taken_over(tmp_path):
    folder = tmp_path / "ds"
    first = start_build(folder, 4, VASERENDER_TEST_SLOW="0.3")
    wait_for_items(folder, 1, first)
    os.killpg(first.pid, signal.SIGKILL)  # the driver and its workers: no clean-up runs
    first.communicate()
    assert json.loads((folder / HOLDER_FILE).read_text())["pid"] == first.pid
    report = build(spec(tmp_path), folder, base=tmp_path, renderer=DOUBLE, progress=False)
    assert report.reused >= 1 and report.reused + report.rendered == 4 and verify(folder) == []
    assert f"taking over the folder from a build that did not stop cleanly: pid {first.pid}" in (
        folder / "job.log").read_text()


def test_lock_is_held_within_one_process_too(tmp_path):
    from vaserender.data.lock import hold_folder

    with hold_folder(tmp_path / "ds"):
        with pytest.raises(FolderBusy, match=f"pid {os.getpid()}"):
            build(spec(tmp_path), tmp_path / "ds", base=tmp_path, renderer=DOUBLE, progress=False)
    assert not (tmp_path / "ds" / "job.json").exists()


# ----------------------------------------------------------------- everything checked first


def test_late_weights_typo_is_refused_before_anything_and_the_fix_then_works(tmp_path):
    out = tmp_path / "ds"
    result = invoke("dataset", "build", *JOB_ARGS, "--weights", "fianl", "-o", out)
    assert result.exit_code == 1 and "unknown weights 'fianl'" in result.output
    assert not out.exists()
    (tmp_path / "w.json").write_text('{"balance": 1.0, "balance": 2.0}')
    result = invoke("dataset", "build", *JOB_ARGS, "--weights", tmp_path / "w.json", "-o", out)
    assert result.exit_code == 1 and "'balance' appears twice" in result.output and not out.exists()
    # The corrected job on the same folder builds.
    build(spec(tmp_path, weights="final"), out, base=tmp_path, renderer=DOUBLE, progress=False)
    assert verify(out) == []


def test_bad_source_weights_seed_and_scheduler_write_nothing(tmp_path):
    out = tmp_path / "ds"
    with pytest.raises(JobError, match="sources\\[0\\]: unknown weights 'nope'"):
        load_spec(None, {"sources": [{"kind": "evolved", "count": 2, "weights": "nope"}]}, base=tmp_path)
    (tmp_path / "job.toml").write_text("seed = 20000000000000000000\n[[sources]]\nkind = 'random'\ncount = 2\n")
    result = invoke("dataset", "build", tmp_path / "job.toml", "-o", out)
    assert result.exit_code == 1 and "'seed' must be in [0, 9223372036854775807]" in result.output
    for address, message in (("not-an-address", "is not a Dask scheduler address"),
                             ("tcp://127.0.0.1:9", "cannot reach the Dask scheduler")):
        result = invoke("dataset", "build", *JOB_ARGS, "--scheduler", address, "--worker-timeout", "2", "-o", out)
        assert result.exit_code == 1 and message in result.output and "Traceback" not in result.output
    assert not out.exists()


def test_unwritable_output_fails_before_rendering(tmp_path):
    (tmp_path / "file").write_text("x")
    result = invoke("dataset", "build", *JOB_ARGS, "-o", tmp_path / "file" / "ds")
    assert result.exit_code == 1 and "file: Not a directory" in result.output
    ro = Path("/proc/sys/ds")  # a read-only file system, whoever runs the tests
    if Path("/proc/sys").is_dir() and os.statvfs("/proc/sys").f_flag & os.ST_RDONLY:
        result = invoke("dataset", "build", *JOB_ARGS, "-o", ro)
        assert result.exit_code == 1 and "Read-only file system" in result.output


# ----------------------------------------------------------------- torn job.json, failed items


@pytest.mark.parametrize("leftover", ["temporary", "empty"])
def test_a_folder_killed_while_job_json_was_written_is_new(tmp_path, leftover):
    root = tmp_path / "ds"
    root.mkdir()
    if leftover == "temporary":
        (root / ".job.json.k2j3.tmp").write_text('{"spec_ha')
    else:
        (root / "job.json").write_bytes(b"")
    build(spec(tmp_path, count=2), root, base=tmp_path, renderer=DOUBLE, progress=False)
    assert verify(root) == [] and not (root / ".job.json.k2j3.tmp").exists()


def test_an_empty_job_json_beside_items_is_refused(tmp_path):
    root = tmp_path / "ds"
    (root / "items").mkdir(parents=True)
    (root / "job.json").write_bytes(b"")
    with pytest.raises(JobError, match="holds a dataset of another job"):
        build(spec(tmp_path, count=2), root, base=tmp_path, renderer=DOUBLE, progress=False)


def test_a_failed_item_leaves_no_image_and_the_dataset_verifies(tmp_path, monkeypatch):
    monkeypatch.setenv("VASERENDER_TEST_FAIL_ITEM", "1")
    monkeypatch.setenv("VASERENDER_TEST_FAIL_ORIENTATION", "inverted")  # the upright image is written first
    root = tmp_path / "ds"
    report = build(spec(tmp_path), root, base=tmp_path, renderer=DOUBLE, retries=0, progress=False)
    assert [f["index"] for f in report.failed] == [1] and "inverted" in report.failed[0]["error"]
    failed_id = report.failed[0]["vase_id"]
    assert len(list(root.glob("*/*_upright.png"))) == 3 and not list(root.rglob(f"{failed_id}*"))
    assert failed_id not in (root / "checksums.sha256").read_text()
    assert verify(root) == []
    result = invoke("dataset", "verify", root)
    assert result.exit_code == 0, result.output


# ----------------------------------------------------------------- workers that cannot start


@pytest.mark.parametrize("renderer, message", [
    ("no_such_module:renderer", "a worker cannot build its renderer (no_such_module:renderer)"),
    ("farm_doubles:dying_renderer", "a worker process died while starting"),
])
def test_a_worker_that_cannot_start_is_one_error(tmp_path, renderer, message):
    root = tmp_path / "ds"
    with pytest.raises(FarmError) as err:
        build(spec(tmp_path, count=2), root, base=tmp_path, renderer=renderer, progress=False)
    assert message in str(err.value)
    assert message in (root / "job.log").read_text() and not (root / "failed.jsonl").exists()


# ----------------------------------------------------------------- signals


def process_group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_sigterm_and_sighup_stop_the_workers_and_resume(tmp_path, sig, code):
    folder = tmp_path / "ds"
    args = [*JOB_ARGS[:1], "6", *JOB_ARGS[2:], "--workers", "2"]
    proc = subprocess.Popen([sys.executable, "-m", "vaserender.cli", "dataset", "build", *args, "-o", str(folder)],
                            env=env(), start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    wait_for_items(folder, 1, proc)
    os.kill(proc.pid, sig)  # the driver alone, as `kill` or a closed terminal does
    out, err = proc.communicate(timeout=120)  # returns only once no worker holds the pipes
    assert proc.returncode == code, err
    assert f"stopped by {sig.name}; run the same command again to resume" in err and "Traceback" not in err
    deadline = time.time() + 30
    while process_group_alive(proc.pid) and time.time() < deadline:
        time.sleep(0.1)
    assert not process_group_alive(proc.pid)  # no worker left rendering into the folder
    assert f"stopped by {sig.name}" in (folder / "job.log").read_text()
    again = subprocess.run([sys.executable, "-m", "vaserender.cli", "dataset", "build", *args, "-o", str(folder)],
                           env=env(), capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert verify(folder) == []


def children(pid: int) -> list[tuple[int, str]]:
    """The live child processes of ``pid`` as (pid, start time), read from /proc."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # gone meanwhile
        if int(fields[1]) == pid and fields[0] != "Z":
            found.append((int(stat.parent.name), fields[19]))
    return found


def alive(process: tuple[int, str]) -> bool:
    """Whether the process (pid, start time) still runs: not gone, not a zombie, not a reused pid."""
    try:
        fields = Path(f"/proc/{process[0]}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return False
    return fields[0] != "Z" and fields[19] == process[1]


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads the process table from /proc")
def test_workers_die_with_a_driver_killed_on_its_own_and_the_resume_is_identical(tmp_path):
    folder = tmp_path / "ds"
    proc = start_build(folder, 6, VASERENDER_TEST_SLOW="5")  # an item takes 10 s: a worker would outlive the check
    wait_for_items(folder, 1, proc)
    workers = [child for child in children(proc.pid) if b"spawn_main" in Path(f"/proc/{child[0]}/cmdline").read_bytes()]
    assert workers, children(proc.pid)
    os.kill(proc.pid, signal.SIGKILL)  # the driver alone: no handler runs, nobody tells the worker
    proc.wait(timeout=30)  # (not its pipes: a surviving worker holds them)
    proc.stdout.close(), proc.stderr.close()
    deadline = time.time() + 3
    while any(map(alive, workers)) and time.time() < deadline:
        time.sleep(0.05)
    assert not [w for w in workers if alive(w)]  # no worker left rendering into the folder
    assert len(list((folder / "items").glob("*.json"))) < 6  # really stopped mid-job
    for out in (folder, tmp_path / "clean"):  # the resume, then a clean build
        run = subprocess.run([sys.executable, "-c", BUILD_SCRIPT, str(out), "6"], env=env(), capture_output=True,
                             text=True, timeout=300)
        assert run.returncode == 0, run.stderr
    assert dataset_bytes(folder) == dataset_bytes(tmp_path / "clean")
    assert verify(folder) == []


# ----------------------------------------------------------------- Dask


def start_dask(tmp_path: Path, *, workers: int = 1) -> tuple[subprocess.Popen, list[subprocess.Popen], str]:
    """A real scheduler and ``workers`` workers (no nanny: a killed worker stays dead) on 127.0.0.1."""
    info = tmp_path / "scheduler.json"
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                  "--port", "0", "--no-dashboard", "--scheduler-file", str(info)],
                                 env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while not info.exists():
        assert time.time() < deadline and scheduler.poll() is None
        time.sleep(0.1)
    time.sleep(0.2)
    address = json.loads(info.read_text())["address"]
    return scheduler, [start_dask_worker(address) for _ in range(workers)], address


def start_dask_worker(address: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--no-nanny",
                             "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"],
                            env=env(VASERENDER_TEST_SLOW="0.5"), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def kill_when(folder: Path, count: int, processes: list[subprocess.Popen]) -> threading.Thread:
    """A thread that SIGKILLs ``processes`` once ``count`` items of ``folder`` are done."""
    def run():
        deadline = time.time() + 120
        while len(list((folder / "items").glob("*.json"))) < count and time.time() < deadline:
            time.sleep(0.05)
        for p in processes:
            p.kill()
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_dask_losing_every_worker_or_the_scheduler_is_one_error_then_resumes(tmp_path):
    folder = tmp_path / "ds"
    scheduler, workers, address = start_dask(tmp_path)
    try:
        kill_when(folder, 1, workers)
        with pytest.raises(FarmError, match="every Dask worker left the scheduler .* run the same command again"):
            build(spec(tmp_path, count=6), folder, base=tmp_path, scheduler=address, renderer=DOUBLE,
                  progress=False, worker_timeout=3)
        assert "every Dask worker left" in (folder / "job.log").read_text()
        workers = [start_dask_worker(address)]
        kill_when(folder, len(list((folder / "items").glob("*.json"))) + 1, [scheduler])
        with pytest.raises(FarmError, match="lost the Dask scheduler .* run the same command again to resume"):
            build(spec(tmp_path, count=6), folder, base=tmp_path, scheduler=address, renderer=DOUBLE,
                  progress=False, worker_timeout=3)
        assert "lost the Dask scheduler" in (folder / "job.log").read_text()
    finally:
        for p in [scheduler, *workers]:
            p.kill()
            p.wait()
    report = build(spec(tmp_path, count=6), folder, base=tmp_path, renderer=DOUBLE, progress=False)
    assert report.reused >= 2 and verify(folder) == []


#: BUILD_SCRIPT on the Dask scheduler at sys.argv[3], exiting as the command line does.
DASK_BUILD_SCRIPT = textwrap.dedent("""
    import sys
    from pathlib import Path
    import click
    from vaserender.data.build import build, load_spec
    from vaserender.cli.common import error_boundary
    out, count = Path(sys.argv[1]), int(sys.argv[2])
    spec = load_spec(None, {"seed": 3, "quality": "draft", "size": 32,
                            "sources": [{"kind": "random", "count": count}]}, base=out.parent)
    try:
        with error_boundary("test build"):
            build(spec, out, base=out.parent, renderer="farm_doubles:silhouette_renderer", progress=False,
                  scheduler=sys.argv[3])
    except click.exceptions.Exit as stop:
        sys.exit(stop.exit_code)
""")


def test_a_dask_task_outliving_its_stopped_driver_writes_nothing_into_the_folder(tmp_path):
    """SIGTERM stops the driver, not a task already running on a Dask worker: that task
    may only write into its own staging folder, which the next build removes."""
    from distributed import LocalCluster

    folder = tmp_path / "ds"
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                      env={"VASERENDER_TEST_SLOW": "1"}) as cluster:  # an item takes 2 s
        proc = subprocess.Popen([sys.executable, "-c", DASK_BUILD_SCRIPT, str(folder), "4", cluster.scheduler_address],
                                env=env(), start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        wait_for_items(folder, 1, proc)  # the worker is rendering the next item
        os.kill(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 143, err
        left = tree(folder)  # what the stopped build left; its lock is free now
        deadline = time.time() + 60
        while not [rel for rel in tree(folder) - left if rel.endswith("_inverted.png")]:  # the task's last image
            assert time.time() < deadline, sorted(tree(folder) - left)
            time.sleep(0.05)
        time.sleep(1)  # the task's last steps after its last image
        late = sorted(tree(folder) - left)
        assert late and all(rel.split("/")[0].startswith(".item-") for rel in late), late
    for out in (folder, tmp_path / "clean"):  # the resume, then a clean build
        run = subprocess.run([sys.executable, "-c", BUILD_SCRIPT, str(out), "4"], env=env(), capture_output=True,
                             text=True, timeout=300)
        assert run.returncode == 0, run.stderr
    assert not [rel for rel in tree(folder) if rel.startswith(".item-")]  # the resume removed the task's leftovers
    assert dataset_bytes(folder) == dataset_bytes(tmp_path / "clean") and verify(folder) == []


def test_locating_an_error_leaves_the_original_alone_once_dask_is_imported():
    import distributed  # noqa: F401 - installs tblib's pickling of exceptions, which changes copy.copy

    from vaserender.errors import GenotypeError

    err = GenotypeError("is missing", index=4, field="breaks")
    moved = err.at(file="v.jsonl", line=7)
    assert (moved.line, err.line, err.file) == (7, None, None)


def test_dataset_build_warns_when_the_size_is_too_small_for_the_preset(tmp_path):
    from click.testing import CliRunner

    from vaserender.cli import main

    res = CliRunner().invoke(main, ["dataset", "build", "--random", "1", "--quality", "draft", "--size", "32",
                                    "--quiet", "-o", str(tmp_path / "ds")])
    assert res.exit_code == 0, res.output
    assert "warning: quality draft at 32 px dissolves into blotches" in res.output
