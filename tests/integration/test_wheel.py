"""An install that is not a checkout: build a wheel, install it into a fresh virtual
environment outside the repository, and train from the demonstrations inside the wheel
and list a suite shipped inside it."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _site_packages(venv: Path) -> Path:
    """The purelib folder of ``venv`` (same layout as the running interpreter's)."""
    rel = Path(sysconfig.get_path("purelib")).relative_to(sysconfig.get_path("data"))
    return venv / rel


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A wheel built from a copy of the project's sources (the checkout stays untouched:
    no build/ folder appears in it)."""
    if shutil.which("pip", path=str(Path(sys.executable).parent)) is None:
        pytest.skip("no pip next to the test interpreter")
    # The build runs offline with this environment's setuptools (Python 3.11's venv
    # brings one; a newer Python's may not).
    pytest.importorskip("setuptools")
    src = tmp_path_factory.mktemp("src")
    shutil.copytree(ROOT / "src" / "bcgail", src / "src" / "bcgail",
                    ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    dist = tmp_path_factory.mktemp("dist")
    # --no-build-isolation: build with this environment's setuptools, offline and fast.
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "-q", "-w", str(dist), str(src)], check=True, capture_output=True)
    (built,) = dist.glob("bcgail-*.whl")
    return built


def test_wheel_holds_the_shipped_data(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    for env_id in ("Hopper-v5", "Walker2d-v5", "KeyDoor-8x8-v0", "KeyDoorRef-12x12-v0"):
        assert f"bcgail/assets/{env_id}/demos.npz" in names
    assert "bcgail/assets/Hopper-v5/expert/policy.pt" in names
    assert "bcgail/assets/Hopper-v5/expert/config.json" in names
    assert "bcgail/assets/CarRacingFast-v0/demos.recipe.json" in names
    assert "bcgail/assets/CarRacingFast-v0/demos.actions.npz" in names
    assert "bcgail/assets/CarRacingFast-v0/expert/policy.pt" in names
    assert "bcgail/assets/CarRacingFast-v0/pursuit.recipe.json" in names
    assert {"bcgail/suites/paper-mujoco.toml", "bcgail/suites/tiny.toml"} <= names


def test_installed_wheel_trains_from_its_own_demos(wheel: Path, tmp_path: Path) -> None:
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    # pip of this environment installs into the new one; --no-deps keeps torch and the
    # rest out of it (reinstalling torch takes minutes) ...
    subprocess.run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"),
                    "install", "-q", "--no-deps", "--no-index", str(wheel)], check=True,
                   capture_output=True)
    site = _site_packages(venv)
    # ... and a .pth line puts this environment's packages after the new venv's own. A
    # plain path line does not run that folder's .pth files, so the editable install of
    # the checkout (src/ on the path) stays out: bcgail can only come from the wheel.
    (site / "deps.pth").write_text(sysconfig.get_path("purelib") + "\n")
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "BCGAIL_DATA")}
    where = subprocess.run([str(venv / "bin" / "python"), "-c",
                            "import bcgail; print(bcgail.__file__)"],
                           cwd=work, env=env, capture_output=True, text=True, check=True)
    assert Path(where.stdout.strip()).is_relative_to(site)
    proc = subprocess.run(
        [str(venv / "bin" / "bcgail"), "train", "--algo", "bc-gail", "--env", "Hopper-v5",
         "--steps", "2048", "--n-envs", "1", "--n-steps", "1024", "--minibatches", "4",
         "--epochs", "2", "--disc-warmup-epochs", "2", "--eval-episodes", "2",
         "--no-tensorboard", "--out", "run"],
        cwd=work, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    config = json.loads((work / "run" / "config.json").read_text())
    # The default demos came out of the installed package, not out of a checkout.
    assert Path(config["demos"]) == site / "bcgail" / "assets" / "Hopper-v5" / "demos.npz"
    final = json.loads((work / "run" / "final.json").read_text())
    assert final["env_steps"] == 2048
    assert final["episodes"] == 2
    assert final["expert_return"] == pytest.approx(3402.4, abs=0.1)
    # A shipped suite resolves by name from the installed package (no suites/ folder of a
    # checkout here); --list stops before --out is touched.
    listed = subprocess.run([str(venv / "bin" / "bcgail"), "run", "tiny", "--list", "--out",
                             "suite"], cwd=work, env=env, capture_output=True, text=True,
                            timeout=120)
    assert listed.returncode == 0, listed.stderr[-2000:]
    assert listed.stdout.splitlines()[0] == "CartPole-v1/ppo/seed0  algo=ppo steps=2048"
    assert not (work / "suite").exists()
