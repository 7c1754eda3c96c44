"""A tiny real dataset as an ML user loads it: typed features, AOV columns, the baseline example."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from vaserender.data.build import build, load_spec
from vaserender.render.images import read_exr

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    base = tmp_path_factory.mktemp("ml")
    values = {"seed": 4, "quality": "draft", "size": 32, "studio": "catalogue",
              "sources": [{"kind": "random", "count": 6}, {"kind": "control", "path": str(ROOT / "scenes/control.jsonl")}],
              "formats": ["imagefolder", "parquet", "exr", "aov-png"],
              "splits": {"train": 0.6, "validation": 0.2, "test": 0.2}}
    root = base / "ds"
    report = build(load_spec(None, values, base=base), root, base=base, progress=False)
    assert report.failed == []
    return root


@pytest.fixture()
def offline(monkeypatch, tmp_path):
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    return str(tmp_path / "cache")


def test_load_dataset_gives_the_cards_typed_features_both_ways(dataset, offline):
    from datasets import ClassLabel, Image, List, Value, load_dataset
    from datasets.info import DatasetInfosDict
    from huggingface_hub import DatasetCard

    by_card = load_dataset(str(dataset), cache_dir=offline)
    by_folder = load_dataset("imagefolder", data_dir=str(dataset), cache_dir=offline)
    assert sorted(by_card) == sorted(by_folder) == ["test", "train", "validation"]
    features = by_card["train"].features
    assert features == by_folder["train"].features
    declared = DatasetInfosDict.from_dataset_card_data(DatasetCard.load(dataset / "README.md").data)
    assert declared["default"].features == features
    assert features["orientation"] == features["preferred_orientation"] == ClassLabel(names=["upright", "inverted"])
    assert features["measures"]["balance"] == Value("float32") and features["standardised"]["smoothness"] == Value("float32")
    assert features["radius"] == List(Value("float64"), length=50)
    assert features["image"] == features["mask"] == features["depth"] == Image()
    assert {k: len(v) for k, v in by_card.items()} == {s.name: s.num_examples for s in
                                                      declared["default"].splits.values()}
    vases = load_dataset(str(dataset), "vases", cache_dir=offline)
    assert vases["train"].features == declared["vases"].features
    assert vases["train"].features["preferred_orientation"] == ClassLabel(names=["upright", "inverted"])
    row = vases["train"][0]
    assert row["upright"].size == row["inverted"].size == (32, 32)


def test_mask_and_depth_columns_match_the_exr_within_quantisation(dataset, offline):
    from datasets import load_dataset

    ds = load_dataset("imagefolder", data_dir=str(dataset), cache_dir=offline)
    checked = 0
    for split in ds:
        for row in ds[split]:
            channels, _ = read_exr(dataset / row["aov_file"])
            exr_mask = channels["mask"].astype(np.float64)
            exr_depth = channels["depth"].astype(np.float64)
            mask = np.asarray(row["mask"], dtype=np.float64) / 255.0
            depth = np.asarray(row["depth"], dtype=np.float64) * row["depth_scale"]
            assert mask.shape == depth.shape == (32, 32)
            assert np.abs(mask - exr_mask).max() <= 0.5 / 255 + 1e-3  # 8 bits against the EXR's half floats
            covered = exr_mask > 0
            assert covered.any() and np.all(depth[~covered] == 0)
            assert np.abs(depth[covered] - exr_depth[covered]).max() <= row["depth_scale"] / 2 + 1e-6
            checked += 1
    assert checked == 2 * 16


def test_baseline_example_runs_and_prints_its_figures(dataset):
    result = subprocess.run([sys.executable, str(ROOT / "examples" / "baseline.py"), str(dataset), "--side", "16"],
                            capture_output=True, text=True, env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=300)
    assert result.returncode == 0, result.stderr
    figures = json.loads(result.stdout)
    assert figures["train_images"] > 0 and figures["test_vases"] == figures["test_images"] // 2
    assert 0.0 <= figures["orientation_accuracy"] <= 1.0 and 0.5 <= figures["majority_rate"] <= 1.0
    assert -1.0 <= figures["style_spearman"] <= 1.0
