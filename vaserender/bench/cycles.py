"""The render benchmark's Blender Cycles comparison: the tool peers would script instead.

Blender's ``bpy`` 5.0 wheel needs NumPy 1.x, so it runs in its own interpreter
(``make blender`` builds ``.venv-blender``): this module writes a job (camera, lights,
materials, meshes), runs :mod:`vaserender.bench.cycles_worker` there, and scores what comes
back. The Cycles scene matches the studio: the same meshes, camera, area lights (one
sided, hidden from the camera), a diffuse backdrop and a Principled glaze standing in
for Mitsuba's rough plastic. The two renderers do not make identical pictures (their
glossy models differ), so each is scored against its own high-sample reference of the
same vases: the question is how long each takes to reach a given error.

Path depth: Mitsuba's ``max_depth`` counts the camera ray and the direct-light segment,
Cycles' ``max_bounces`` counts indirect bounces, so depth 6 is 4 bounces.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import tempfile
from importlib.resources import as_file
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from vaserender.errors import ParameterError
from vaserender.bench.metrics import Reference, flip_map, flip_summary, psnr_db, reference_mse
from vaserender.core.genotype import Genotypes
from vaserender.render.studio import Quality, Studio
from vaserender.resources import cycles_worker

#: The script run under Blender's Python (:mod:`vaserender.bench.cycles_worker`).
WORKER = cycles_worker()

#: (label, samples, OIDN, denoise quality) of the Cycles runs; 4 bounces as Mitsuba's depth 6.
CYCLES_RUNS: list[tuple[str, int, bool, str]] = [
    ("cycles 1 spp + OIDN fast", 1, True, "FAST"),
    ("cycles 4 spp + OIDN high", 4, True, "HIGH"),
    ("cycles 16 spp + OIDN high", 16, True, "HIGH"),
    ("cycles 64 spp", 64, False, "HIGH"),
]


def mitsuba_look_at(origin: Sequence[float], target: Sequence[float], up: Sequence[float]) -> np.ndarray:
    """Mitsuba's ``look_at`` as a 4x4 matrix: local +z towards the target, +x to the left."""
    o, t, u = (np.asarray(v, dtype=np.float64) for v in (origin, target, up))
    d = (t - o) / np.linalg.norm(t - o)
    left = np.cross(u, d)
    left /= np.linalg.norm(left)
    new_up = np.cross(d, left)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = left, new_up, d, o
    return m


def blender_camera(origin: Sequence[float], target: Sequence[float]) -> np.ndarray:
    """A Blender camera's world matrix: it looks along local -z with +y up (world +z up)."""
    o, t = np.asarray(origin, dtype=np.float64), np.asarray(target, dtype=np.float64)
    d = (t - o) / np.linalg.norm(t - o)
    right = np.cross(d, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, d)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, up, -d, o
    return m


def check_studio(studio: Studio) -> None:
    """Raise :class:`ParameterError` unless the Cycles scene can match ``studio`` (a catalogue-like one)."""
    problems = []
    if studio.camera.projection != "perspective":
        problems.append("a perspective camera")
    if studio.material.type != "roughplastic":
        problems.append("a roughplastic glaze")
    if studio.backdrop.type != "cyclorama":
        problems.append("a cyclorama backdrop")
    if studio.ambient > 0:
        problems.append("no ambient light")
    if studio.alpha == "object":
        problems.append("an opaque picture")
    if problems:
        raise ParameterError(f"the Cycles comparison needs {', '.join(problems)} (like the catalogue studio); "
                         f"{studio.name!r} does not have them")


def cycles_job(studio: Studio, genotypes: Genotypes, quality: Quality, *, size: int, threads: int,
               out_dir: Path, runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Write the meshes of ``genotypes`` and return the worker's job for ``runs``."""
    from vaserender.render.mitsuba import camera_origin, cyclorama, cyclorama_grade, vase_mesh

    check_studio(studio)
    arrays: dict[str, np.ndarray] = {}
    for i in range(len(genotypes)):
        m = vase_mesh(genotypes, i, segments=quality.segments, subdivisions=quality.subdivisions)
        arrays[f"vase_{i}_v"], arrays[f"vase_{i}_f"] = m.vertices, m.faces.astype(np.int32)
    if studio.backdrop.type == "cyclorama":
        bd = studio.backdrop
        m = cyclorama(bd.distance, bd.radius, bd.extent, studio.camera.azimuth)
        arrays["backdrop_v"], arrays["backdrop_f"] = m.vertices, m.faces.astype(np.int32)
        if bd.floor_colour is not None:
            t = cyclorama_grade()[:, None]
            arrays["backdrop_c"] = ((1.0 - t) * np.asarray(bd.floor_colour) + t * np.asarray(bd.colour)).astype(np.float32)
    np.savez(out_dir / "meshes.npz", **arrays)
    origin, target = camera_origin(studio)
    lights = []
    for light in studio.lights:
        w, h = light.size
        matrix = mitsuba_look_at(light.position, light.target, (0, 0, 1)) @ np.diag([w / 2.0, h / 2.0, 1.0, 1.0])
        lights.append({"matrix": matrix.tolist(), "colour": list(light.colour), "intensity": light.intensity})
    return {
        "size": size, "threads": threads, "vases": len(genotypes),
        "exposure": float(studio.exposure),
        "camera": {"matrix": blender_camera(origin, target).tolist(), "fov": studio.camera.fov,
                   "near": 0.05, "far": max(4.0 * studio.camera.distance, 500.0)},
        "lights": lights,
        "backdrop": {"colour": list(studio.backdrop.colour)},
        # Blender's roughness is the square root of the GGX alpha.
        "material": {"colour": list(studio.material.colour), "roughness": math.sqrt(studio.material.roughness),
                     "ior": studio.material.ior},
        "meshes": str(out_dir / "meshes.npz"),
        "runs": list(runs),
        "out": str(out_dir),
        "result": str(out_dir / "result.json"),
    }


def run_cycles(python: str, job: dict[str, Any], out_dir: Path, *, timeout: float | None = None) -> dict[str, Any]:
    """Run the worker under ``python`` and return its result; Blender's log goes to ``cycles.log``."""
    path = out_dir / "job.json"
    path.write_text(json.dumps(job))
    log = out_dir / "cycles.log"
    with open(log, "w") as f, as_file(WORKER) as worker:
        proc = subprocess.run([python, str(worker), str(path)], stdout=f, stderr=subprocess.STDOUT,
                              timeout=timeout, env={**os.environ, "PYTHONNOUSERSITE": "1"})
    if proc.returncode != 0 or not Path(job["result"]).is_file():
        tail = log.read_text(errors="replace").splitlines()[-15:]
        raise RuntimeError(f"the Cycles worker under {python} failed (exit {proc.returncode}):\n" + "\n".join(tail))
    return json.loads(Path(job["result"]).read_text())


def check_python(python: str) -> str:
    """The Blender version under ``python``, or a clear error naming the fix."""
    try:
        proc = subprocess.run([python, "-c", "import bpy; print(bpy.app.version_string)"],
                              capture_output=True, text=True, timeout=300)
    except (OSError, subprocess.TimeoutExpired) as err:
        raise RuntimeError(f"cannot run {python}: {err}; build it with `make blender`") from None
    if proc.returncode != 0:
        raise RuntimeError(f"{python} has no usable bpy module ({proc.stderr.strip().splitlines()[-1:]}); "
                           "build one with `make blender` and pass --blender .venv-blender/bin/python")
    return proc.stdout.strip().splitlines()[-1]


def compare(
    python: str, studio: Studio, genotypes: Genotypes, quality: Quality, *, size: int, threads: int,
    reference_spp: int = 1024, runs: Sequence[tuple[str, int, bool, str]] = CYCLES_RUNS,
    max_bounces: int = 4,
) -> dict[str, Any]:
    """Cycles' seconds per image, PSNR and ꟻLIP against its own reference, per run.

    The reference is two halves of ``reference_spp / 2`` samples with different seeds,
    so its own noise can be taken out as in the Mitsuba references.
    """
    version = check_python(python)
    with tempfile.TemporaryDirectory(prefix="vaserender-cycles-") as tmp:
        out = Path(tmp)
        specs = [{"label": f"reference_{h}", "samples": reference_spp // 2, "denoise": False,
                  "max_bounces": max_bounces, "seed": 1_000_003 + 7919 * h} for h in (0, 1)]
        specs += [{"label": label, "samples": spp, "denoise": oidn, "denoise_quality": dq,
                   "max_bounces": max_bounces, "seed": 0} for label, spp, oidn, dq in runs]
        job = cycles_job(studio, genotypes, quality, size=size, threads=threads, out_dir=out, runs=specs)
        result = run_cycles(python, job, out)

        def image(label: str, i: int) -> np.ndarray:
            rgb = np.load(out / f"{label}_{i}.npy")
            return np.concatenate([rgb * np.float32(2.0 ** studio.exposure), np.ones_like(rgb[..., :1])], axis=-1)

        refs = [Reference(halves=np.stack([image("reference_0", i), image("reference_1", i)])) for i in range(len(genotypes))]
        report: dict[str, Any] = {
            "blender": version, "size": size, "threads": threads, "vases": len(genotypes),
            "mesh": {"segments": quality.segments, "subdivisions": quality.subdivisions},
            "max_bounces": max_bounces,
            "reference": {"spp": reference_spp, "noise_psnr_db": [psnr_db(r.noise_mse) for r in refs],
                          "seconds": [round(a + b, 1) for a, b in zip(result["runs"]["reference_0"]["seconds"],
                                                                      result["runs"]["reference_1"]["seconds"])]},
            "runs": {},
        }
        for label, spp, oidn, dq in runs:
            seconds = result["runs"][label]["seconds"]
            mse = [reference_mse(image(label, i), refs[i]) for i in range(len(genotypes))]
            flips = np.stack([flip_map(image(label, i), refs[i].image) for i in range(len(genotypes))])
            steady = seconds[1:] or seconds
            report["runs"][label] = {
                "samples": spp, "denoise": f"OIDN {dq.lower()}" if oidn else "none",
                "first_image_s": round(seconds[0], 4),
                "s_per_image": round(float(np.mean(steady)), 4),
                "psnr_mean_db": psnr_db(float(np.mean(mse))),
                "psnr_noise_free_mean_db": psnr_db(float(np.mean([m - r.noise_mse for m, r in zip(mse, refs)]))),
                **flip_summary(flips),
            }
    return report


def lead(ours: dict[str, dict[str, Any]], cycles: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """For each of our presets: the fastest Cycles run at least as good (noise-free PSNR) and the time ratio."""
    out = {}
    for name, preset in ours.items():
        good = [(run["s_per_image"], label) for label, run in cycles.items()
                if run["psnr_noise_free_mean_db"] >= preset["psnr_noise_free_mean_db"]]
        if good:
            seconds, label = min(good)
            out[name] = {"cycles_run": label, "speedup": round(seconds / preset["s_per_image"], 2)}
        else:
            best = max(cycles, key=lambda k: cycles[k]["psnr_noise_free_mean_db"])
            out[name] = {"cycles_run": None, "best_cycles_run": best,
                         "note": "no Cycles run reached this preset's PSNR"}
    return out


__all__ = ["CYCLES_RUNS", "WORKER", "blender_camera", "check_python", "check_studio", "compare", "cycles_job", "lead",
           "mitsuba_look_at", "run_cycles"]
