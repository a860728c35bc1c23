"""The runtime package never imports ``segue.testing`` (reference implementations and test
helpers, used only by test/ and bench/)."""
from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "segue"
TESTING = PACKAGE / "testing"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imported_modules(source: str, module: str, is_package: bool = False) -> set[str]:
    """Absolute names of every module that the code of ``module`` imports (relative imports
    resolved; ``from a import b`` yields both ``a`` and ``a.b``, since ``b`` may be a module)."""
    package = module.split(".") if is_package else module.split(".")[:-1]
    names: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            names.add(mod)
            names.update(f"{mod}.{alias.name}" for alias in node.names)
    return names


def _file_imports(path: Path) -> set[str]:
    return _imported_modules(path.read_text(), _module_name(path), path.name == "__init__.py")


def _runtime_files() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if TESTING not in p.parents)


def _is_testing(name: str) -> bool:
    return name == "segue.testing" or name.startswith("segue.testing.")


def test_the_import_scanner_sees_every_kind_of_import():
    # the forms a runtime module could use to reach segue.testing, also inside functions
    source = ("from ..testing import fusion\nfrom segue import testing\n"
              "import segue.testing.gmm as g\nfrom .semantic_map import SemanticMap\n"
              "def f():\n    from . import io\n")
    names = _imported_modules(source, "segue.mapping.probe")
    assert {"segue.testing", "segue.testing.fusion", "segue.testing.gmm",
            "segue.mapping.semantic_map", "segue.mapping.io"} <= names
    assert "segue.testing.x" in _imported_modules("from ..testing import x", "segue.sim",
                                                  is_package=True)
    assert {"segue.transforms", "numpy"} <= _file_imports(PACKAGE / "exploration" / "gmm.py")
    assert _is_testing("segue.testing") and not _is_testing("segue.testing_tools")


def test_no_runtime_module_imports_segue_testing():
    files = _runtime_files()
    assert len(files) > 40  # the whole package, not an empty glob
    offenders = {str(p.relative_to(PACKAGE.parent)): sorted(n for n in _file_imports(p)
                                                           if _is_testing(n))
                 for p in files}
    offenders = {k: v for k, v in offenders.items() if v}
    assert not offenders, f"runtime modules import segue.testing: {offenders}"


# the ROS-free runtime modules (the ROS shells under segue/ros need a workspace's messages)
_RUNTIME_ENTRY_POINTS = ["segue.episode", "segue.eval.runner", "segue.eval.figures",
                         "segue.exploration", "segue.mapping.io", "segue.mapping.metrics",
                         "segue.sim.navigation_server", "segue.perception.simulated"]


def test_importing_the_runtime_package_loads_no_testing_module():
    code = ("import importlib, sys\n"
            f"for m in {_RUNTIME_ENTRY_POINTS!r}:\n"
            "    importlib.import_module(m)\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[:2] == ['segue', 'testing'])\n"
            "print(len(sys.modules), bad)\n"
            "sys.exit(1 if bad else 0)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=PACKAGE.parent)
    assert r.returncode == 0, r.stdout + r.stderr


_PEP585_604 = re.compile(r"\b(list|tuple|dict|set|frozenset|type)\[|\|")


def _config_annotations_3_9_plus(source: str) -> list[str]:
    """Fields of ``*Config`` / ``*Settings`` dataclasses annotated with ``tuple[...]``,
    ``list[...]``, ``X | None`` and the like: segue.config.from_dict evaluates these annotations
    (typing.get_type_hints), which raises TypeError under Python 3.8 (the robot's Noetic)."""
    bad = []
    for node in ast.walk(ast.parse(source)):
        if not (isinstance(node, ast.ClassDef) and node.name.endswith(("Config", "Settings"))):
            continue
        if not any("dataclass" in ast.unparse(d) for d in node.decorator_list):  # novermin
            continue
        for st in node.body:
            if not isinstance(st, ast.AnnAssign):
                continue
            text = ast.unparse(st.annotation)  # novermin
            if _PEP585_604.search(text):
                bad.append(f"{node.name}.{ast.unparse(st.target)}: {text}")  # novermin
    return bad


@pytest.mark.skipif(sys.version_info < (3, 9),
                    reason="reads the annotations with ast.unparse (3.9+); under 3.8 itself every "
                           "Config is parsed for real by the other tests")
def test_config_annotations_evaluate_under_python_3_8():
    probe = ("@dataclass(frozen=True)\nclass XConfig:\n    a: tuple[float, ...] = ()\n"
             "    b: Optional[Tuple[int, int]] = None\n    c: str | None = None\n"
             "class Other:\n    d: list[int]\n")
    assert _config_annotations_3_9_plus(probe) == ["XConfig.a: tuple[float, ...]",
                                                   "XConfig.c: str | None"]
    bad = {str(p.relative_to(PACKAGE.parent)): _config_annotations_3_9_plus(p.read_text())
           for p in PACKAGE.rglob("*.py")}
    bad = {k: v for k, v in bad.items() if v}
    assert not bad, f"use typing.Tuple / List / Dict / Optional in Config fields: {bad}"
