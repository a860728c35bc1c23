"""``rosrun segue <node>`` resolves exactly one executable in the ``make build`` layout.

The workspace's src/segue used to be a link to the whole checkout, which holds .build and so the
workspace itself: rosrun's ``find -L`` looped through it, found 9 candidates for ``sim`` and gave
up. Now src/segue is a folder of links to the checkout's entries without .build (Makefile,
``src-links``). Needs the built workspace's environment (``make test`` has it); skipped without.
"""
import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
NODES = ("sim", "explorer", "semantic_mapper")


def _rospack_find():
    if shutil.which("rosrun") is None or shutil.which("rospack") is None:
        pytest.skip("rosrun / rospack not installed")
    p = subprocess.run(["rospack", "find", "segue"], capture_output=True, text=True, timeout=60)
    if p.returncode != 0:
        pytest.skip("segue is not on ROS_PACKAGE_PATH (source .build/ws/devel/setup.bash)")
    return Path(p.stdout.strip())


def test_source_space_does_not_contain_the_workspace():
    pkg = _rospack_find()
    if pkg.resolve() == REPO.resolve() and pkg != REPO:
        pytest.fail(f"{pkg} links to the whole checkout (which holds .build): rosrun loops")
    assert not (pkg / ".build").exists(), f"{pkg}/.build exists: rosrun's find -L loops"
    assert (pkg / "package.xml").is_file() and (pkg / "scripts" / "sim").is_file()


@pytest.mark.parametrize("node", NODES)
def test_rosrun_resolves_one_executable(node):
    _rospack_find()
    p = subprocess.run(["rosrun", "--prefix", "echo", "segue", node, "--help"],
                       stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=120,
                       env=dict(os.environ))
    lines = [ln for ln in p.stdout.splitlines() if ln.strip()]
    assert p.returncode == 0, p.stdout + p.stderr
    assert len(lines) == 1 and "non-unique" not in p.stdout + p.stderr, p.stdout + p.stderr
    exe, arg = lines[0].rsplit(" ", 1)
    assert arg == "--help" and Path(exe).name == node and os.access(exe, os.X_OK), lines[0]
