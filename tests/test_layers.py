"""The library (``stepopt``) sits below the apps (``services``): no library module imports the app layer,
Zenoh or process management. Read from the source, so that an import inside a function counts too."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LIBRARY = ROOT / "stepopt"
FORBIDDEN = {"services", "zenoh", "subprocess", "multiprocessing"}
"""Top-level modules the library never imports: the apps, the network, child processes."""


def imported_modules(source: str, filename: str = "<source>") -> set[str]:
    """Top-level names of the modules ``source`` imports (absolute imports, anywhere in the file)."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(source, filename)):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
        elif (
            isinstance(node, ast.Call)
            and getattr(node.func, "attr", getattr(node.func, "id", "")) in ("import_module", "__import__")
            and node.args
            and isinstance(node.args[0], ast.Constant)
        ):
            out.add(str(node.args[0].value).split(".")[0])
    return out


def test_no_library_module_imports_the_app_layer_zenoh_or_processes() -> None:
    modules = sorted(LIBRARY.rglob("*.py"))
    assert len(modules) > 100  # the whole library, not an empty glob
    bad = {
        str(p.relative_to(ROOT)): sorted(imported_modules(p.read_text(encoding="utf-8"), str(p)) & FORBIDDEN)
        for p in modules
    }
    assert {k: v for k, v in bad.items() if v} == {}


@pytest.mark.parametrize(
    "line",
    [
        "import zenoh",
        "from services.client import PlannerClient",
        "def f():\n    import subprocess",
        "import importlib\nimportlib.import_module('services.cli')",
    ],
)
def test_the_check_sees_a_forbidden_import(line: str) -> None:
    """The check can fail: each of these lines, in a library module, would be refused."""
    assert imported_modules(line) & FORBIDDEN


def test_the_apps_are_one_package_above_the_library() -> None:
    """The processes and commands live in ``services``; the library's package names no app."""
    assert (ROOT / "services" / "cli.py").is_file() and (ROOT / "services" / "commands").is_dir()
    assert not (LIBRARY / "cli.py").exists() and not (LIBRARY / "services").exists()
