"""Renderer, studios and the ``render`` command: tiny renders (32-64 px) only.

Reference statistics live in tests/data/render_reference.json; regenerate them with
``python -m vaserender.cli.render_refs`` after a deliberate change.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from vaserender.cli import main
from vaserender.core.genotype import Genotypes, sample
from vaserender.io import write_records
from vaserender.core.profile import profiles
from vaserender.render.studio import (
    Camera,
    StudioError,
    available_studios,
    load_qualities,
    load_quality,
    load_studio,
)

SCENES = Path(__file__).resolve().parents[1] / "scenes"


# --------------------------------------------------------------------------- studios (pure)


def test_shipped_studios_and_presets_load():
    assert {"catalogue", "thesis", "silhouette"} <= set(available_studios())
    for name in ("catalogue", "thesis", "silhouette"):
        studio = load_studio(name)
        assert studio.name == name and studio.camera.frame > 0
    presets = load_qualities()
    assert {"draft", "standard", "fine", "final"} <= set(presets)
    order = [presets[n] for n in ("draft", "standard", "fine", "final")]
    assert all(a.psnr_target < b.psnr_target for a, b in zip(order, order[1:]))
    assert all(q.psnr_measured >= q.psnr_target for q in order)


def test_a_studio_is_a_file(tmp_path):
    text = (SCENES / "thesis.toml").read_text().replace("[0.56, 0.62, 0.68]", "[0.7, 0.2, 0.2]")
    path = tmp_path / "red.toml"
    path.write_text(text)
    studio = load_studio(path)
    assert studio.name == "red" and studio.material.colour == (0.7, 0.2, 0.2)
    assert studio.digest() != load_studio("thesis").digest()


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda t: t.replace('type = "diffuse"', 'type = "velvet"'), "material.type"),
        (lambda t: t.replace("fov = 4.0", "fov = -3"), "camera.fov"),
        (lambda t: t.replace("[0.56, 0.62, 0.68]", "[0.5, 2.0, 0.5]"), "material.colour"),
        (lambda t: t.replace("intensity = 20.0", "intensity = 'bright'"), "lights[0].intensity"),
        (lambda t: t + "\nfocus = 3\n", "focus"),
        (lambda t: t.replace("[camera]", "[camera"), "not valid TOML"),
    ],
)
def test_malformed_studio_names_file_and_key(tmp_path, edit, words):
    path = tmp_path / "bad.toml"
    path.write_text(edit((SCENES / "thesis.toml").read_text()))
    with pytest.raises(StudioError) as err:
        load_studio(path)
    assert str(path) in str(err.value) and words in str(err.value)


def test_unknown_studio_and_quality():
    with pytest.raises(StudioError, match="available: .*catalogue"):
        load_studio("nowhere")
    with pytest.raises(StudioError, match="unknown quality"):
        load_quality("ultra")


def test_quality_file_is_validated(tmp_path):
    path = tmp_path / "quality.toml"
    path.write_text('[quick]\nsampler = "orthogonal"\nspp = 16\n')
    with pytest.raises(StudioError, match=r"quick.spp.*square of a prime"):
        load_qualities(path)
    path.write_text('[quick]\nsampler = "sobol"\n')
    with pytest.raises(StudioError, match=r"quick.sampler"):
        load_qualities(path)


def test_old_llvm_is_refused_with_the_fix(monkeypatch):
    import drjit as dr

    from vaserender.render import mitsuba as render

    monkeypatch.setattr(render, "_backend_checked", {})
    monkeypatch.setattr(dr.detail, "llvm_version", lambda: (15, 0, 7))
    with pytest.raises(render.RendererUnavailable, match="libllvm19.*DRJIT_LIBLLVM_PATH"):
        render.check_backend()


def test_help_does_not_import_mitsuba():
    code = "import sys; from vaserender.cli import main\n" \
           "try:\n    main(['render', '--help'])\nexcept SystemExit:\n    pass\n" \
           "assert 'mitsuba' not in sys.modules and 'drjit' not in sys.modules, 'imported'"
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)


# --------------------------------------------------------------------------- renders


@pytest.fixture(scope="module")
def vases() -> Genotypes:
    return sample(np.random.default_rng(11), 3)


@pytest.fixture(scope="module")
def catalogue_standard():
    from vaserender.render.mitsuba import Renderer

    with Renderer(load_studio("catalogue"), load_quality("standard"), size=32, threads=2) as r:
        yield r


def test_reference_statistics():
    from vaserender.cli import render_refs

    reference = json.loads(render_refs.REFERENCE_FILE.read_text())
    stats = render_refs.compute()
    assert render_refs.compare(reference["cases"], stats["cases"]) == []


def test_same_item_same_pixels(catalogue_standard, vases):
    a = catalogue_standard.render(vases, 0, orientation="upright", seed=5, aovs=True)
    catalogue_standard.render(vases, 1, orientation="inverted", seed=9)  # something in between
    b = catalogue_standard.render(vases, 0, orientation="upright", seed=5, aovs=True)
    assert np.array_equal(a.rgba, b.rgba)
    for name in a.aovs:
        assert np.array_equal(a.aovs[name], b.aovs[name])
    c = catalogue_standard.render(vases, 0, orientation="upright", seed=6)
    assert not np.array_equal(a.rgba, c.rgba)


def test_inverted_is_the_flipped_genotype(catalogue_standard, vases):
    a = catalogue_standard.render(vases, 2, orientation="inverted", seed=3)
    b = catalogue_standard.render(vases.flip(), 2, orientation="upright", seed=3)
    assert np.array_equal(a.rgba, b.rgba)
    assert a.metadata["orientation"] == "inverted"


def test_no_recompilation_between_vases(catalogue_standard, vases):
    from vaserender.render.mitsuba import kernel_log

    catalogue_standard.render(vases, 0, seed=1, aovs=True)  # warm: compiles once
    with kernel_log() as log:
        for i in (1, 2):  # different vertex and face counts
            catalogue_standard.render(vases, i, orientation="inverted", seed=i, aovs=True)
    assert log, "no kernel was recorded"
    assert [k for k in log if k["compiled"]] == []


def test_metadata_records_the_preset(catalogue_standard, vases):
    img = catalogue_standard.render(vases, 0, seed=4)
    meta = img.metadata
    assert meta["studio"] == "catalogue" and meta["quality"] == "standard" and meta["seed"] == 4
    assert meta["settings"]["spp"] == load_quality("standard").spp
    assert meta["settings"]["filter"] == "box" and meta["software"]["mitsuba"]


@pytest.mark.parametrize("kind", ["skin", "solid"])
def test_silhouette_area_matches_genotype(vases, kind):
    """Orthographic side view at elevation 0: the mask area is 2∫R dH, in pixels, within 2 %."""
    from vaserender.render.mitsuba import Renderer

    studio = load_studio("silhouette")
    studio = dataclasses.replace(studio, camera=Camera(projection="orthographic", elevation=0.0,
                                                       frame=8.0, target_height=2.5))
    quality = dataclasses.replace(load_quality("final"), aov_spp=49)
    size = 64
    px_per_unit = size / studio.camera.frame
    with Renderer(studio, quality, size=size, threads=2, mesh_kind=kind) as r:
        for i in range(len(vases)):
            prof = profiles(vases[i], subdivisions=quality.subdivisions)
            radius = np.minimum(prof.radius[0], studio.camera.frame / 2)  # what fits in the frame
            h = prof.height[0]
            expected = 2.0 * np.sum((radius[1:] + radius[:-1]) / 2 * np.diff(h)) * px_per_unit**2
            img = r.render(vases, i, seed=2, aovs=True)
            area = float(img.aovs["mask"].sum())
            assert area == pytest.approx(expected, rel=0.02), (i, area, expected)
            assert np.array_equal(img.aovs["mask"], img.rgba[..., 3])


def test_aovs_are_consistent(catalogue_standard, vases):
    img = catalogue_standard.render(vases, 1, seed=2, aovs=True)
    mask, depth, normal, albedo = (img.aovs[k] for k in ("mask", "depth", "normal", "albedo"))
    assert mask.shape == (32, 32) and normal.shape == albedo.shape == (32, 32, 3)
    assert 0 <= mask.min() and mask.max() <= 1 and mask.max() == 1
    inside = mask == 1
    assert np.all(depth[inside] > 0) and np.all(depth[mask == 0] == 0)
    # Unit normals, but for the few pixels across a crease (the lip), whose samples average two.
    length = np.linalg.norm(normal[inside], axis=1)
    assert np.all(length <= 1.01) and np.mean(np.abs(length - 1) <= 0.1) >= 0.99


def test_renderer_rejects_bad_arguments(vases):
    from vaserender.render.mitsuba import Renderer

    with pytest.raises(ValueError, match="size"):
        Renderer(load_studio("thesis"), load_quality("draft"), size=0)
    with Renderer(load_studio("silhouette"), load_quality("draft"), size=16, threads=2) as r:
        with pytest.raises(ValueError, match="orientation"):
            r.render(vases, 0, orientation="sideways")
        with pytest.raises(ValueError, match="seed"):
            r.render(vases, 0, seed=-1)


# --------------------------------------------------------------------------- command


@pytest.fixture()
def vase_file(tmp_path, vases) -> Path:
    path = tmp_path / "vases.jsonl"
    write_records(path, vases[:1].records())
    return path


def test_render_command_writes_named_images(tmp_path, vase_file):
    from PIL import Image

    from vaserender.render.images import read_exr, read_png_metadata

    out = tmp_path / "images"
    result = CliRunner().invoke(main, ["render", str(vase_file), "-o", str(out), "--size", "32",
                                       "--quality", "draft", "--studio", "silhouette", "--exr"])
    assert result.exit_code == 0, result.output
    vid = json.loads(vase_file.read_text().splitlines()[0])["id"]
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([f"{vid}_upright.png", f"{vid}_inverted.png", f"{vid}_upright.exr",
                            f"{vid}_inverted.exr", "render.json"])
    with Image.open(out / f"{vid}_upright.png") as im:
        assert im.mode == "RGBA" and im.size == (32, 32)
    meta = read_png_metadata(out / f"{vid}_inverted.png")
    assert meta["studio"] == "silhouette" and meta["orientation"] == "inverted"
    assert meta["settings"]["name"] == "draft" and "mitsuba" in meta["software"]
    channels, exr_meta = read_exr(out / f"{vid}_upright.exr")
    assert {"R", "G", "B", "A", "mask", "depth", "normal.X", "albedo.R"} <= set(channels)
    assert exr_meta["seed"] == meta["seed"] or exr_meta["orientation"] == "upright"
    summary = json.loads((out / "render.json").read_text())
    assert len(summary["images"]) == 2 and summary["failed"] == []


@pytest.mark.parametrize(
    "args, words",
    [
        (["--studio", "nowhere"], "unknown studio"),
        (["--size", "0"], "--size"),
        (["--size", "100000"], "--size"),
        (["--quality", "ultra"], "unknown quality"),
    ],
)
def test_render_command_bad_input_fails_before_rendering(tmp_path, vase_file, args, words):
    out = tmp_path / "never"
    result = CliRunner().invoke(main, ["render", str(vase_file), "-o", str(out), *args])
    assert result.exit_code == 1 and words in result.output
    assert not out.exists()


def test_render_command_malformed_studio_file(tmp_path, vase_file):
    bad = tmp_path / "bad.toml"
    bad.write_text((SCENES / "thesis.toml").read_text().replace("elevation = 8.0", "elevation = 400"))
    out = tmp_path / "never"
    result = CliRunner().invoke(main, ["render", str(vase_file), "-o", str(out), "--studio", str(bad)])
    assert result.exit_code == 1 and "camera.elevation" in result.output and str(bad) in result.output
    assert not out.exists()


def test_render_command_bad_genotypes_and_unwritable_output(tmp_path, vase_file):
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"x": [0, 0, 0, 0], "breaks": [0, 0, 0]}\n')
    result = CliRunner().invoke(main, ["render", str(bad), "-o", str(tmp_path / "out")])
    assert result.exit_code == 1 and "line 1" in result.output
    blocker = tmp_path / "file"
    blocker.write_text("")
    result = CliRunner().invoke(main, ["render", str(vase_file), "-o", str(blocker / "sub")])
    assert result.exit_code == 1 and "not writable" in result.output


def test_scene_lists_lights_in_studio_order_every_time():
    """The emitter order decides which light a random number picks: it must never vary."""
    from vaserender.render.mitsuba import Renderer

    studio = load_studio("catalogue")
    expected = [f"light_{i}" for i in range(len(studio.lights))]
    for _ in range(8):
        with Renderer(studio, load_quality("draft"), size=16, threads=2) as r:
            ids = [s.id() for s in r._scene.shapes()]
        assert [i for i in ids if i.startswith("light_")] == expected


def test_plain_backdrop_edges_are_denoised_with_the_picture():
    """On an opaque plain backdrop the picture is denoised whole: compositing the
    backdrop after denoising left the 1-spp silhouette aliased (24-25 dB here)."""
    from vaserender.bench.metrics import psnr_db, reference_mse
    from vaserender.bench.render import reference_image
    from vaserender.render.mitsuba import Renderer

    studio = load_studio("thesis")
    vases = sample(np.random.default_rng(5), 2)
    refs = [reference_image(studio, vases, i, size=64, spp=1024, threads=2) for i in range(2)]
    with Renderer(studio, load_quality("standard"), size=64, threads=2) as r:
        scores = [psnr_db(reference_mse(r.render(vases, i, seed=i).rgba, refs[i]) - refs[i].noise_mse) for i in range(2)]
    assert min(scores) > 28.0, scores


# --------------------------------------------------------------------------- seeds, names, one render path


def test_item_seeds_and_names_are_frozen():
    """The farm's scheme, frozen: changing it would change the pixels of every existing dataset."""
    from vaserender.render.output import image_name, image_seed, item_seeds

    assert item_seeds(0, 0) == tuple(int(v) for v in np.random.SeedSequence((0, 0)).generate_state(2))
    assert item_seeds(11, 3) == (520846937, 3839253123)
    assert (image_seed(11, 3, "upright"), image_seed(11, 3, "inverted")) == item_seeds(11, 3)
    assert item_seeds(11, 4) != item_seeds(11, 3) and item_seeds(12, 3) != item_seeds(11, 3)
    assert item_seeds(11, 4) != item_seeds(12, 3)
    assert image_name("3fa2c1b07d9e", "inverted") == "3fa2c1b07d9e_inverted"


@pytest.mark.parametrize("vase_id", ["../etc", "a/b", "", ".hidden", "a b", "é", "x" * 129, "a.b"])
def test_an_id_that_is_not_a_safe_stem_is_refused(vase_id):
    from vaserender.render.output import UnsafeIdError, image_name

    with pytest.raises(UnsafeIdError, match="cannot name a file"):
        image_name(vase_id, "upright")


def test_render_to_files_writes_checksummed_files_and_isolates_a_failure(tmp_path, vases):
    import hashlib

    from vaserender.render.images import read_exr, read_png_metadata
    from vaserender.render.mitsuba import Renderer
    from vaserender.render.output import item_seeds
    from vaserender.render.pipeline import job_vases, render_to_files, renderer_function

    ids = ["a", "b", "c"]
    with Renderer(load_studio("silhouette"), load_quality("draft"), size=16, threads=2) as r:
        real = renderer_function(r)

        def render(vase, **kw):
            if vase.index == 1:
                raise RuntimeError("vase b cannot be rendered")
            return real(vase, **kw)

        outcomes = list(render_to_files(render, job_vases(ids, vases, job_seed=5), tmp_path, exr=True))
    assert [(o.vase.vase_id, o.orientation) for o in outcomes] == [
        (v, o) for v in ids for o in ("upright", "inverted")]
    assert [o.seed for o in outcomes] == [s for i in range(3) for s in item_seeds(5, i)]
    assert [o.error is None for o in outcomes] == [True, True, False, False, True, True]
    assert "cannot be rendered" in str(outcomes[2].error) and outcomes[2].files == ()
    for o in outcomes[:2] + outcomes[4:]:
        stem = f"{o.vase.vase_id}_{o.orientation}"
        assert [f.path for f in o.files] == [f"{stem}.png", f"{stem}.exr"]
        for f in o.files:
            assert f.sha256 == hashlib.sha256((tmp_path / f.path).read_bytes()).hexdigest()
        meta = read_png_metadata(tmp_path / f"{stem}.png")
        assert meta["vase_id"] == o.vase.vase_id and meta["seed"] == o.seed and meta["orientation"] == o.orientation
        assert read_exr(tmp_path / f"{stem}.exr")[1]["vase_id"] == o.vase.vase_id
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        f"{v}_{o}.{ext}" for v in "ac" for o in ("upright", "inverted") for ext in ("png", "exr"))


def test_render_command_and_dataset_build_write_the_same_png_bytes(tmp_path):
    """Item i of a dataset job with seed S is vase i of ``render --seed S``, byte for byte."""
    from vaserender.data.build import build, load_spec
    from vaserender.data.sources import expand_sources
    from vaserender.data.job import image_path, make_items

    values = {"seed": 7, "studio": "catalogue", "quality": "draft", "size": 32,
              "sources": [{"kind": "random", "count": 2}]}
    spec = load_spec(None, values, base=tmp_path)
    build(spec, tmp_path / "ds", base=tmp_path, progress=False)
    expansion = expand_sources(spec, base=tmp_path)
    items = make_items(spec, expansion.ids, expansion.sources, expansion.genotypes)
    vase_file = tmp_path / "dataset_vases.jsonl"
    write_records(vase_file, [{"id": it.vase_id, "x": list(it.x), "breaks": list(it.breaks)} for it in items])
    out = tmp_path / "render"
    result = CliRunner().invoke(main, ["render", str(vase_file), "-o", str(out), "--seed", "7", "--studio", "catalogue",
                                       "--quality", "draft", "--size", "32"])
    assert result.exit_code == 0, result.output
    for it in items:
        for o in ("upright", "inverted"):
            ours = (out / f"{it.vase_id}_{o}.png").read_bytes()
            assert ours == (tmp_path / "ds" / image_path(it, o)).read_bytes(), (it.index, o)
    # The seed matters: another job seed gives other pixels.
    other = tmp_path / "other"
    result = CliRunner().invoke(main, ["render", str(vase_file), "-o", str(other), "--seed", "8", "--studio", "catalogue",
                                       "--quality", "draft", "--size", "32", "--orientations", "upright"])
    assert result.exit_code == 0, result.output
    vid = items[0].vase_id
    assert (other / f"{vid}_upright.png").read_bytes() != (out / f"{vid}_upright.png").read_bytes()


def test_render_command_refuses_an_id_that_is_not_a_file_name(tmp_path, vases):
    bad = tmp_path / "bad.jsonl"
    write_records(bad, [{**vases[:1].records()[0], "id": "../outside"}])
    out = tmp_path / "never"
    result = CliRunner().invoke(main, ["render", str(bad), "-o", str(out), "--quality", "draft", "--size", "16"])
    assert result.exit_code == 1 and "'../outside' cannot name a file" in result.output
    assert not out.exists() and not (tmp_path / "outside_upright.png").exists()


# --------------------------------------------------------------------------- survey grade, clean sizes


def test_survey_grade_needs_measured_psnr_flip_and_size():
    from vaserender.render.studio import Quality, size_warning, survey_grade

    good = Quality(name="good", psnr_measured=48.0, flip_measured=0.025, min_size=128)
    assert survey_grade(good, 512)[0] is True
    ok, reason = survey_grade(good, 64)
    assert not ok and "128 px" in reason and "blotches" in reason
    assert not survey_grade(dataclasses.replace(good, psnr_measured=44.0), 512)[0]
    assert not survey_grade(dataclasses.replace(good, flip_measured=0.04), 512)[0]
    ok, reason = survey_grade(dataclasses.replace(good, flip_measured=0.0), 512)
    assert not ok and "no ꟻLIP measured" in reason
    # The settings as recorded in an image's metadata decide the same way; older ones lack ꟻLIP.
    assert survey_grade(good.settings(), 512)[0] is True
    old = {k: v for k, v in good.settings().items() if k not in ("flip_measured", "min_size")}
    assert survey_grade(old, 512)[0] is False
    # Shipped presets by name; a flat studio is never denoised, so no size is too small for it.
    assert survey_grade("final", 512)[0] is True
    draft = load_quality("draft")
    assert size_warning(draft, draft.min_size) is None and size_warning(draft, draft.min_size - 1)
    assert size_warning(draft, 16, load_studio("silhouette")) is None


def test_render_command_warns_below_the_clean_size(tmp_path, vase_file):
    args = ["render", str(vase_file), "-o", str(tmp_path / "im"), "--size", "24", "--quality", "draft",
            "--orientations", "upright"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    assert "warning: quality draft at 24 px dissolves" in result.output
    result = CliRunner().invoke(main, args + ["--studio", "silhouette"])
    assert result.exit_code == 0 and "warning" not in result.output


def test_graded_backdrop_is_a_cyclorama_setting(tmp_path):
    catalogue = load_studio("catalogue")
    assert catalogue.backdrop.floor_colour is not None
    assert "floor_colour" not in load_studio("thesis").to_dict()["backdrop"]  # ungraded: digest unchanged
    text = (SCENES / "thesis.toml").read_text().replace("[backdrop]", "[backdrop]\nfloor_colour = [0.1, 0.1, 0.1]")
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(StudioError, match="floor_colour' needs a cyclorama"):
        load_studio(tmp_path / "bad.toml")


def test_emitters_are_weighted_by_the_light_they_send_to_the_vase():
    from vaserender.render.mitsuba import emitter_weight
    from vaserender.render.studio import Light

    target = np.array([0.0, 0.0, 2.0])
    near = Light(name="a", position=(0.0, -5.0, 2.0), target=(0.0, 0.0, 2.0), size=(1.0, 1.0), intensity=2.0)
    far = dataclasses.replace(near, position=(0.0, -10.0, 2.0))
    assert emitter_weight(far, target) == pytest.approx(emitter_weight(near, target) / 4)
    assert emitter_weight(dataclasses.replace(near, intensity=6.0), target) == pytest.approx(
        3 * emitter_weight(near, target))
    # Turned 60 degrees away from the vase, a rectangle covers half the solid angle.
    turned = dataclasses.replace(near, target=(5.0 * np.sin(np.radians(60)), -5.0 + 5.0 * np.cos(np.radians(60)), 2.0))
    assert emitter_weight(turned, target) == pytest.approx(emitter_weight(near, target) / 2)
    key, fill, rim = (emitter_weight(light, target) for light in load_studio("catalogue").lights)
    assert key > fill and key > rim


def test_denoised_standard_is_not_blotchy():
    """The standard preset at 128 px against a stored converged picture (ꟻLIP): the old
    recipe (one independent sample per pixel under the denoiser) left a mottled glaze
    and ragged edges, 0.076-0.083 here over four seeds; standard scores 0.048-0.050."""
    from PIL import Image

    from vaserender.bench.metrics import flip_map
    from vaserender.cli import render_refs
    from vaserender.render.mitsuba import Renderer

    srgb = np.asarray(Image.open(render_refs.DENOISE_FILE), np.float64) / 255.0
    linear = np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)
    reference = np.concatenate([linear, np.ones_like(linear[..., :1])], axis=-1)
    studio, index, size, _, preset, seed = render_refs.DENOISE_CASE
    vases = render_refs.case_genotypes()
    standard = load_quality(preset)
    old = dataclasses.replace(standard, sampler="independent", spp=1, backdrop_light="traced", outline_spp=0)

    def flip(quality):
        with Renderer(load_studio(studio), quality, size=size, threads=2) as r:
            return float(flip_map(r.render(vases, index, seed=seed).rgba, reference).mean())

    bound = 0.06
    assert flip(standard) < bound < flip(old)
