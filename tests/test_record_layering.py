"""stepopt.record is a library: none of its modules imports the app layer, Zenoh or subprocess (read from the
source, so that a lazy import inside a function counts too)."""

from __future__ import annotations

import ast
from pathlib import Path

RECORD = Path(__file__).resolve().parents[1] / "stepopt" / "record"
FORBIDDEN = ("services", "zenoh", "subprocess")


def _imports(path: Path) -> set[str]:
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out


def test_no_record_module_imports_the_app_layer() -> None:
    modules = sorted(RECORD.rglob("*.py"))
    assert len(modules) > 15
    bad = {str(p.relative_to(RECORD)): sorted(_imports(p) & set(FORBIDDEN)) for p in modules}
    assert {k: v for k, v in bad.items() if v} == {}


def test_the_live_view_dependency_is_imported_only_when_a_sink_is_made() -> None:
    import subprocess
    import sys

    code = (
        "import sys, stepopt.record.live, stepopt.record.writer, services.recording, services.commands.simulate; "
        "assert 'foxglove' not in sys.modules, 'foxglove imported at module import'"
    )
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
