"""One distribution, one namespace: kernels/, scenes/, train/ install as robotmover.kernels/.scenes/.train."""

from __future__ import annotations

import pathlib
import subprocess
import sys
import tomllib
import zipfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
MAPPED = {"robotmover.kernels": "kernels", "robotmover.scenes": "scenes", "robotmover.train": "train"}


def _pyproject():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_every_package_folder_is_listed():
    cfg = _pyproject()
    listed = set(cfg["packages"])
    dirs = cfg["package-dir"]
    found = set()
    for pkg, folder in dirs.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder)
            found.add(".".join([pkg, *rel.parts]) if rel.parts else pkg)
    assert found == listed, f"packages in pyproject.toml {sorted(listed)} != folders {sorted(found)}"


def test_the_installed_namespace_maps_the_top_level_folders():
    import robotmover.kernels
    import robotmover.scenes
    import robotmover.train

    for mod, folder in ((robotmover.kernels, "kernels"), (robotmover.scenes, "scenes"), (robotmover.train, "train")):
        assert pathlib.Path(mod.__file__).resolve().parent == ROOT / folder


def test_a_regular_wheel_holds_the_mapped_packages_and_the_robot_model(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                    str(tmp_path), str(ROOT)], check=True, capture_output=True)
    wheel = next(tmp_path.glob("robotmover-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    for path in ("robotmover/kernels/contact.py", "robotmover/scenes/builder.py", "robotmover/scenes/robots/spot_arm.xml",
                 "robotmover/train/runner.py", "robotmover/demos/synthetic.py", "robotmover/env.py"):
        assert path in names, f"{path} missing from the wheel"
    assert not any(n.startswith(("kernels/", "scenes/", "train/", "tests/")) for n in names)
    entry = next(n for n in names if n.endswith("entry_points.txt"))
    assert "robotmover = robotmover.cli:main" in zipfile.ZipFile(wheel).read(entry).decode()
