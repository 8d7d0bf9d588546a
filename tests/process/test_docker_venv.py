"""No Docker engine runs here, so the image's Python environment is built the way docker/Dockerfile builds it, in a
venv: the files its COPY lines name, then its `pip install .` from them, the sources removed after (as its RUN
does). Then the image's ENTRYPOINT and CMD start from the venv, and every package the project declares is imported
from what was installed, not from this tree (a package missing from the COPY lines would fail here, not in a
user's `docker build`). The dependencies come from this machine's (the venv sees the system's site-packages):
what is checked is the project's own build and the Dockerfile's file list, not PyPI."""

import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def dockerfile_steps() -> tuple[list[tuple[str, str]], str]:
    """The COPY lines (source, destination) before the `pip install`, and that RUN's command."""
    copies, run = [], None
    for line in (ROOT / "docker" / "Dockerfile").read_text().splitlines():
        if m := re.match(r"COPY\s+(.+)\s+(\S+)$", line):
            if run is None:
                *sources, dest = m[0].split()[1:]
                copies += [(s, dest) for s in sources]
        elif line.startswith("RUN pip install"):
            run = line.removeprefix("RUN ")
    assert run is not None, "the Dockerfile installs nothing with pip"
    return copies, run


def test_the_images_python_environment_builds_in_a_venv_and_runs_its_entrypoint(tmp_path):
    copies, run = dockerfile_steps()
    assert run == "pip install . && rm -rf /src", run  # what this test replays
    src = tmp_path / "src"
    src.mkdir()
    for source, dest in copies:  # WORKDIR /src: "./" and "./name" are under it
        target = src / dest.removeprefix("./") if dest not in ("./", ".") else src / Path(source).name
        (shutil.copytree if (ROOT / source).is_dir() else shutil.copy)(ROOT / source, target)
    venv = tmp_path / "venv"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # the image has no PYTHONPATH to this tree
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    build = subprocess.run([str(py), "-m", "pip", "install", "--no-deps", "--quiet", "."],
                           cwd=src, capture_output=True, text=True, timeout=120, env=env)
    assert build.returncode == 0, build.stdout + build.stderr
    shutil.rmtree(src)  # the image keeps only what pip installed
    packages = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]
    names = [p.rstrip("*") for p in packages["include"]]
    where = subprocess.run([str(py), "-c", "import importlib, sys\nfor n in sys.argv[1:]: "
                            "print(importlib.import_module(n).__file__)", *names],
                           cwd=tmp_path, capture_output=True, text=True, timeout=60, env=env)
    assert where.returncode == 0, where.stderr
    files = where.stdout.split()
    assert len(files) == len(names) and all(f.startswith(str(venv)) for f in files), files
    entry = subprocess.run([str(venv / "bin" / "flightstack"), "up", "--help"], cwd=tmp_path, capture_output=True,
                           text=True, timeout=60, env=env)  # ENTRYPOINT ["flightstack"], CMD ["up"]
    assert entry.returncode == 0 and "--speed" in entry.stdout, entry.stdout + entry.stderr
