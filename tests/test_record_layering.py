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
