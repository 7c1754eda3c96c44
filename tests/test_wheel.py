"""The wheel works without the source tree: studios, presets, the demo job and its control set
are packaged, and every command finds them from any working directory.

The wheel is built from a copy of the project (so the checkout gets no ``build/``), installed
into a fresh virtual environment, and run from a folder outside the source tree. To avoid
downloading the heavy dependencies again, the new environment sees the third-party packages
of the environment running the tests through a ``.pth`` line: a plain path line, so the
``.pth`` files there (the editable install's finder among them) are not run.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "README.md", "vaserender", "scenes")

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    work = tmp_path_factory.mktemp("wheel")
    src = work / "src"
    src.mkdir()
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copyfile(ROOT / name, src / name)
    run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w", str(work / "dist"), str(src)], cwd=work)
    (path,) = (work / "dist").glob("vaserender-*.whl")
    return path


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> Path:
    """A fresh environment holding the wheel, with the current environment's dependencies visible."""
    root = tmp_path_factory.mktemp("venv") / "env"
    run([sys.executable, "-m", "venv", "--without-pip", str(root)])
    python = root / "bin" / "python"
    run([sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet", "--no-deps", "--no-index", str(wheel)])
    purelib = Path(run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).strip())
    # After the install, so pip never sees the outer environment's vaserender.
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (purelib / "outer_dependencies.pth").write_text("".join(f"{p}\n" for p in sorted(deps)))
    return root


def clean_env() -> dict[str, str]:
    """The environment without anything pointing at the source tree or another catalogue."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VASERENDER_SCENES", "PYTHONHOME")}
    return {**env, "PYTHONNOUSERSITE": "1"}


def run(cmd: list, *, cwd: Path | None = None) -> str:
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, env=clean_env(), capture_output=True, text=True)
    assert proc.returncode == 0, f"{' '.join(map(str, cmd))} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def test_the_wheel_holds_every_module_and_data_file(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    package = {p.relative_to(ROOT).as_posix() for p in (ROOT / "vaserender").rglob("*")
               if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"}
    scenes = {"vaserender/" + p.relative_to(ROOT).as_posix() for p in (ROOT / "scenes").rglob("*") if p.is_file()}
    assert {"vaserender/scenes/jobs/demo.toml", "vaserender/scenes/control.jsonl",
            "vaserender/resources/standardisation-v1.json", "vaserender/survey/web/index.html"} <= scenes | package
    assert package - names == set()
    assert scenes - names == set()


def test_the_installed_package_is_the_wheel_not_the_source_tree(venv, tmp_path):
    code = ("import sys, vaserender; from vaserender.resources import scenes; "
            "print(vaserender.__file__); print(scenes()); print(*(type(f).__name__ for f in sys.meta_path))")
    file, catalogue, finders = run([venv / "bin" / "python", "-c", code], cwd=tmp_path).splitlines()
    assert Path(file).is_relative_to(venv)
    assert Path(catalogue) == Path(file).parent / "scenes"
    assert "Editable" not in finders


def test_render_every_studio_and_the_demo_outside_the_source_tree(venv, tmp_path):
    cli = venv / "bin" / "vaserender"
    studios = run([venv / "bin" / "python", "-c",
                   "from vaserender.render.studio import available_studios; print(*available_studios())"], cwd=tmp_path)
    shipped = sorted(p.stem for p in (ROOT / "scenes").glob("*.toml") if p.name != "quality.toml")
    assert studios.split() == shipped
    run([cli, "sample", "-n", "1", "--seed", "3", "-o", "vase.jsonl"], cwd=tmp_path)
    for studio in shipped:
        run([cli, "render", "vase.jsonl", "-o", studio, "--studio", studio, "--size", "32", "--quality", "draft",
             "--orientations", "upright", "--threads", "2"], cwd=tmp_path)
        assert len(list((tmp_path / studio).glob("*_upright.png"))) == 1
    out = run([cli, "demo", "-o", "demo", "--quiet"], cwd=tmp_path)
    assert "verified" in out
    assert "control 4" in out  # the job's relative path found the packaged control set


def test_the_reference_renders_need_a_source_checkout(venv, tmp_path):
    proc = subprocess.run([str(venv / "bin" / "python"), "-m", "vaserender.cli.render_refs"], cwd=tmp_path,
                          env=clean_env(), capture_output=True, text=True)
    assert proc.returncode == 1
    assert "source checkout" in proc.stderr and "Traceback" not in proc.stderr
