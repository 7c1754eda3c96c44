import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from farm_doubles import dataset_bytes

from vaserender.errors import JobError
from vaserender.data.build import build, load_spec
from vaserender.data.verify import verify


DOUBLE = "farm_doubles:silhouette_renderer"
ROOT = Path(__file__).resolve().parent.parent


def spec(tmp_path, **overrides):
    values = {"seed": 3, "quality": "draft", "size": 32, "sources": [{"kind": "random", "count": 6}], **overrides}
    return load_spec(None, values, base=tmp_path)


def ledger(root: Path) -> list[dict]:
    return [json.loads(l) for l in (root / "ledger.jsonl").read_text().splitlines()]


def test_tiny_real_dataset_loads_with_datasets(tmp_path):
    root = tmp_path / "ds"
    s = spec(tmp_path, sources=[{"kind": "random", "count": 4}, {"kind": "control", "path": str(ROOT / "scenes/control.jsonl"), "count": 2}],
             webdataset=True, splits={"train": 0.5, "validation": 0.25, "test": 0.25})
    report = build(s, root, base=tmp_path, progress=False)
    assert report.failed == [] and report.counts["vases"] == 6 and report.counts["images"] == 12
    assert verify(root) == []
    from datasets import load_dataset

    ds = load_dataset("imagefolder", data_dir=str(root), cache_dir=str(tmp_path / "cache"))
    assert sorted(ds) == ["test", "train", "validation"]
    assert sum(len(ds[k]) for k in ds) == 12
    row = ds["train"][0]
    assert row["image"].size == (32, 32)
    names = ds["train"].features["orientation"].names
    assert names == ["upright", "inverted"] and set(row["measures"]) >= {"birkhoff_original", "balance"}
    assert isinstance(row["is_preferred_orientation"], bool)
    for split in ds:
        by_vase = {}
        for r in ds[split]:
            by_vase.setdefault(r["vase_id"], set()).add(names[r["orientation"]])
        assert all(v == {"upright", "inverted"} for v in by_vase.values())
    import tarfile

    members = []
    for shard in sorted((root / "shards").glob("*.tar")):
        with tarfile.open(shard) as tar:
            members += tar.getnames()
    assert len(members) == 24 and all(n.count(".") == 1 for n in members)
    # Real renders: the vase darkens the white backdrop somewhere in every image.
    from PIL import Image

    for png in (root / "train").glob("*.png"):
        pixels = np.asarray(Image.open(png).convert("L"), dtype=float)
        assert pixels.min() < 0.8 * pixels.max()


def test_verify_reports_tampering(tmp_path):
    root = tmp_path / "ds"
    build(spec(tmp_path, sources=[{"kind": "random", "count": 2}]), root, base=tmp_path, renderer=DOUBLE, progress=False)
    png = next((root / "train").glob("*.png"))
    png.write_bytes(png.read_bytes() + b"x")
    (root / "train" / "extra.png").write_bytes(b"y")
    problems = verify(root)
    assert any("checksum mismatch" in p and png.name in p for p in problems)
    assert any("extra.png: not listed" in p for p in problems)


def _start_and_stop(cli, args, folder, sig, target):
    """Start a build, send ``sig`` once ``target`` items are done; return the exit code and stderr."""
    proc = subprocess.Popen(cli + ["dataset", "build", *args, "-o", str(folder)], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if len(list((folder / "items").glob("*.json"))) >= target:
            break
        time.sleep(0.05)
    if sig == signal.SIGKILL:
        os.killpg(proc.pid, sig)  # the driver and its workers, as a crash or an OOM kill would
    else:
        os.kill(proc.pid, sig)  # Ctrl-C reaches the driver
    _, err = proc.communicate(timeout=60)
    return proc.returncode, err


def test_resume_after_kill_or_interrupt_is_byte_identical(tmp_path):
    args = ["--random", "5", "--control", str(ROOT / "scenes/control.jsonl"), "--quality", "draft", "--size", "32",
            "--seed", "11", "--quiet"]
    cli = [sys.executable, "-m", "vaserender.cli"]
    clean = tmp_path / "clean"
    subprocess.run(cli + ["dataset", "build", *args, "-o", str(clean)], check=True, capture_output=True)
    reference = dataset_bytes(clean)
    for sig, target in ((signal.SIGKILL, 3), (signal.SIGINT, 7)):  # fixed kill points: a failure reproduces
        folder = tmp_path / sig.name
        code, err = _start_and_stop(cli, args, folder, sig, target)
        done_before = len(list((folder / "items").glob("*.json")))
        assert code != 0 and done_before < 15  # really stopped mid-job
        if sig == signal.SIGINT:
            assert code == 130 and "run the same command again to resume" in err
        result = subprocess.run(cli + ["dataset", "build", *args, "-o", str(folder)], capture_output=True, text=True)
        assert result.returncode == 0, result.stderr
        assert dataset_bytes(folder) == reference, sig.name
        assert sorted({r["index"] for r in ledger(folder) if r["status"] == "done"}) == list(range(15))


def test_dead_worker_item_is_retried_and_nothing_is_lost(tmp_path, monkeypatch):
    monkeypatch.setenv("VASERENDER_TEST_DIE_ITEM", "2")
    monkeypatch.setenv("VASERENDER_TEST_MARKS", str(tmp_path))
    root = tmp_path / "ds"
    report = build(spec(tmp_path), root, base=tmp_path, renderer=DOUBLE, progress=False)
    assert (tmp_path / "died-2").exists()  # the worker really died once
    assert report.failed == [] and report.counts["vases"] == 6
    done = [r["index"] for r in ledger(root) if r["status"] == "done"]
    assert sorted(done) == list(range(6))  # each exactly once
    assert next(r for r in ledger(root) if r["index"] == 2)["attempts"] == 2
    assert verify(root) == []


def test_always_failing_item_is_recorded_and_the_rest_finish(tmp_path, monkeypatch):
    monkeypatch.setenv("VASERENDER_TEST_FAIL_ITEM", "4")
    root = tmp_path / "ds"
    report = build(spec(tmp_path), root, base=tmp_path, renderer=DOUBLE, retries=2, progress=False)
    assert [f["index"] for f in report.failed] == [4] and report.failed[0]["attempts"] == 3
    failed = [json.loads(l) for l in (root / "failed.jsonl").read_text().splitlines()]
    assert failed[0]["index"] == 4 and "cannot be rendered" in failed[0]["error"]
    assert report.counts["vases"] == 5 and verify(root) == []
    # Fixed, the same command resumes and renders only the missing item.
    monkeypatch.delenv("VASERENDER_TEST_FAIL_ITEM")
    again = build(spec(tmp_path), root, base=tmp_path, renderer=DOUBLE, progress=False)
    assert again.rendered == 1 and again.reused == 5 and not (root / "failed.jsonl").exists()


def test_one_and_two_workers_give_identical_datasets(tmp_path):
    one, two = tmp_path / "one", tmp_path / "two"
    s = spec(tmp_path, sources=[{"kind": "random", "count": 4}])
    build(s, one, base=tmp_path, workers=1, progress=False)
    build(s, two, base=tmp_path, workers=2, progress=False)
    assert dataset_bytes(one) == dataset_bytes(two)
    assert len({r["worker"] for r in ledger(two)}) == 2


def test_dask_local_cluster_equals_embedded(tmp_path):
    from distributed import LocalCluster

    s = spec(tmp_path, sources=[{"kind": "random", "count": 3}])
    embedded, dask = tmp_path / "embedded", tmp_path / "dask"
    build(s, embedded, base=tmp_path, progress=False)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        build(s, dask, base=tmp_path, scheduler=cluster.scheduler_address, progress=False)
    assert dataset_bytes(embedded) == dataset_bytes(dask)


def test_other_job_in_folder_is_refused_and_untouched(tmp_path):
    root = tmp_path / "ds"
    build(spec(tmp_path, sources=[{"kind": "random", "count": 2}]), root, base=tmp_path, renderer=DOUBLE, progress=False)
    before = dataset_bytes(root)
    with pytest.raises(JobError, match="holds a dataset of another job"):
        build(spec(tmp_path, sources=[{"kind": "random", "count": 3}]), root, base=tmp_path, renderer=DOUBLE, progress=False)
    assert dataset_bytes(root) == before


@pytest.mark.parametrize("overrides, message", [
    ({"sources": [{"kind": "sketch", "count": 2}]}, "'kind' must be one of"),
    ({"sources": [{"kind": "random"}]}, "needs 'count' >= 1"),
    ({"size": 0}, "'size' must be in"),
    ({"splits": {"train": 0.5, "test": 0.2}}, "must add up to 1"),
    ({"colour": "red"}, "unknown key 'colour'"),
    ({"studio": "nowhere"}, "nowhere"),
])
def test_bad_specs_are_rejected_with_the_key(tmp_path, overrides, message):
    with pytest.raises(Exception, match=message):
        spec(tmp_path, **overrides)
