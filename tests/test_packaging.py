"""A plain (non-editable) install carries the MJCF: the wheel holds assets/ as laelaps_dmc.assets."""

import importlib.util
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(importlib.util.find_spec("setuptools") is None, reason="needs setuptools to build the wheel")
def test_wheel_contains_the_mjcf(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", str(ROOT),
                    "-w", str(tmp_path)], check=True, cwd=tmp_path)
    wheel = next(tmp_path.glob("laelaps_dmc-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    assert "laelaps_dmc/assets/laelaps.xml" in names
    # every module of every subpackage, so that a package left out of pyproject's list cannot go unnoticed
    source = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "laelaps_dmc").rglob("*.py"))
    missing = [p for p in source if p not in names]
    assert not missing, f"not in the wheel (add their package to pyproject.toml [tool.setuptools] packages): {missing}"


def test_asset_path_finds_the_model():
    from laelaps_dmc.env.robot import asset_path
    assert Path(asset_path("laelaps.xml")).is_file()
    with pytest.raises(FileNotFoundError, match="no_such.xml"):
        asset_path("no_such.xml")
