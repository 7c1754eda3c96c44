"""Package data: the shipped catalogue, the standardisation tables and the lookup order."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from vaserender import io
from vaserender.bench.cycles import WORKER
from vaserender.data.build import load_spec
from vaserender.errors import InputError
from vaserender.render.studio import SCENES_DIR, available_studios, load_quality, load_studio, scenes_dirs
from vaserender.resources import scenes, standardisation_file, standardisation_versions, web_asset

ROOT = Path(__file__).resolve().parents[1]


def test_the_shipped_catalogue_is_the_top_level_scenes_folder():
    assert Path(str(scenes())).resolve() == (ROOT / "scenes").resolve()
    assert (scenes() / "jobs" / "demo.toml").is_file()
    assert Path(str(scenes_dirs()[-1])).resolve() == Path(str(SCENES_DIR)).resolve()


def test_local_and_environment_catalogues_come_before_the_shipped_one(tmp_path, monkeypatch):
    thesis = (ROOT / "scenes" / "thesis.toml").read_text()
    local = tmp_path / "work" / "scenes"
    local.mkdir(parents=True)
    (local / "catalogue.toml").write_text(thesis.replace('description = "', 'description = "local: '))
    (local / "mine.toml").write_text(thesis)
    monkeypatch.chdir(tmp_path / "work")
    monkeypatch.delenv("VASERENDER_SCENES", raising=False)
    assert load_studio("catalogue").description.startswith("local: ")
    assert load_studio("thesis").source == str(SCENES_DIR / "thesis.toml")
    assert {"catalogue", "mine", "silhouette", "thesis"} <= set(available_studios())

    other = tmp_path / "other"
    other.mkdir()
    (other / "catalogue.toml").write_text(thesis.replace('description = "', 'description = "env: '))
    (other / "quality.toml").write_text('[draft]\nsampler = "independent"\nspp = 3\n')
    monkeypatch.setenv("VASERENDER_SCENES", str(other))
    assert load_studio("catalogue").description.startswith("env: ")
    assert load_quality("draft").spp == 3


def test_the_demo_job_finds_its_control_set_in_the_shipped_catalogue(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    job = Path(str(scenes())) / "jobs" / "demo.toml"
    spec = load_spec(job, {}, base=tmp_path)
    (control,) = [s for s in spec.sources if s.kind == "control"]
    assert Path(control.path) == (ROOT / "scenes" / "control.jsonl").resolve()


def test_standardisation_tables_load_by_version_or_path(tmp_path):
    assert 1 in standardisation_versions()
    assert io.STANDARDISATION_FILE == standardisation_file(io.STANDARDISATION_VERSION)
    shipped = json.loads(standardisation_file(1).read_text(encoding="utf-8"))
    table = io.load_standardisation(1)
    assert io.load_standardisation() == io.load_standardisation(io.STANDARDISATION_VERSION)
    assert table.mean == io.load_standardisation(Path(str(standardisation_file(1)))).mean
    name = next(iter(table.mean))
    edited = tmp_path / "table.json"
    shipped["measures"][name]["mean"] += 1.0
    edited.write_text(json.dumps(shipped))
    assert io.load_standardisation(edited).mean[name] == pytest.approx(table.mean[name] + 1.0)
    with pytest.raises(InputError, match=r"version 99 \(shipped: .*1"):
        io.load_standardisation(99)


def test_the_web_survey_and_the_cycles_worker_are_shipped():
    assert "<!--TEXTS-->" in web_asset("index.html").read_text(encoding="utf-8")
    assert web_asset("texts.html").is_file() and web_asset("survey.js").is_file()
    assert "bpy" in WORKER.read_text(encoding="utf-8")
