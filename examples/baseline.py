"""A learning baseline: do the pictures of a vaserender dataset carry its labels?

Trains on the train split and predicts on the test split, from downsampled grey pixels
only (no measures, no genotype):

- the preferred orientation of each test vase: a logistic regression (on 64 principal
  components of the pixels) scores how likely each image shows its vase the preferred
  way up; the vase's preferred orientation is the way up of its higher-scoring image.
  Reported as accuracy against the majority-class rate of the test vases.
- the style score of each test image: ridge regression on the pixels, reported as the
  Spearman correlation with the true scores.

Usage (needs the ``examples`` extra: scikit-learn)::

    python examples/baseline.py outputs/ds [--side 32]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
from PIL import Image
from scipy.stats import spearmanr
from sklearn.decomposition import PCA
from sklearn.linear_model import LogisticRegression, RidgeCV
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

COLUMNS = ["file_name", "split", "vase_id", "orientation", "preferred_orientation", "is_preferred_orientation",
           "style_score"]


def pixels(path: Path, side: int) -> np.ndarray:
    """``(side * side,)`` grey levels in [0, 1], transparent pixels on white."""
    with Image.open(path) as im:
        im = im.convert("RGBA")
        im = Image.alpha_composite(Image.new("RGBA", im.size, "white"), im).convert("L")
        return np.asarray(im.resize((side, side), Image.Resampling.BOX), dtype=np.float32).ravel() / 255.0


def preferred_by_vase(rows: list[dict], scores: np.ndarray) -> dict[str, str]:
    """Each vase's predicted preferred orientation: the way up of its image with the higher score."""
    by_vase: dict[str, dict[str, float]] = {}
    for row, score in zip(rows, scores):
        by_vase.setdefault(row["vase_id"], {})[row["orientation"]] = float(score)
    return {v: "upright" if s.get("upright", 0.0) >= s.get("inverted", 0.0) else "inverted" for v, s in by_vase.items()}


def baseline(root: Path, *, side: int = 32, seed: int = 0) -> dict:
    """Fit on the train split, score on the test split; returns the figures."""
    start = time.perf_counter()
    rows = pq.read_table(root / "images.parquet", columns=COLUMNS).to_pylist()
    train = [r for r in rows if r["split"] == "train"]
    test = [r for r in rows if r["split"] == "test"]
    if not train or not test:
        raise SystemExit(f"{root}: needs images in both the train and the test split")
    x_train = np.stack([pixels(root / r["file_name"], side) for r in train])
    x_test = np.stack([pixels(root / r["file_name"], side) for r in test])

    components = min(64, len(train) - 1, x_train.shape[1])
    classifier = make_pipeline(StandardScaler(), PCA(components, random_state=seed),
                               LogisticRegression(max_iter=2000))
    classifier.fit(x_train, [r["is_preferred_orientation"] for r in train])
    shown_preferred = classifier.predict_proba(x_test)[:, list(classifier.classes_).index(True)]
    predicted = preferred_by_vase(test, shown_preferred)
    truth = {r["vase_id"]: r["preferred_orientation"] for r in test}
    accuracy = float(np.mean([predicted[v] == truth[v] for v in truth]))
    upright = float(np.mean([t == "upright" for t in truth.values()]))

    regressor = make_pipeline(StandardScaler(), RidgeCV(alphas=np.logspace(-2, 4, 13)))
    regressor.fit(x_train, [r["style_score"] for r in train])
    rho = spearmanr(regressor.predict(x_test), [r["style_score"] for r in test]).statistic
    return {
        "dataset": str(root), "side": side, "train_images": len(train), "test_images": len(test),
        "test_vases": len(truth),
        "orientation_accuracy": round(accuracy, 4), "majority_rate": round(max(upright, 1.0 - upright), 4),
        "style_spearman": round(float(rho), 4), "seconds": round(time.perf_counter() - start, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", type=Path, help="a dataset folder made by `vaserender dataset build`")
    parser.add_argument("--side", type=int, default=32, help="downsample images to side x side pixels (default 32)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the PCA's randomised solver (default 0)")
    args = parser.parse_args()
    print(json.dumps(baseline(args.dataset, side=args.side, seed=args.seed), indent=2))


if __name__ == "__main__":
    main()
