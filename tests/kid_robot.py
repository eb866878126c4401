"""The second humanoid of tests/test_robot_model.py, "kid", as files a user would write: every link and joint of
the generated model renamed ``kid_...``, soles 0.18 × 0.10 m, with its robot config and a planner config whose
``[wholebody]`` table puts the body spheres on the kid's frames (docs/robots.md walks through the same steps)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROBOT_DIR = ROOT / "models" / "robot"


def make_kid(out: Path) -> tuple[Path, Path]:
    """Write ``kid.urdf``, ``kid.robot.toml`` and ``kid.planner.toml`` into ``out``; return the two configs."""
    params = out / "kid.toml"
    text = (ROBOT_DIR / "hrp2like.toml").read_text()
    text = text.replace('name = "hrp2like"', 'name = "kid"').replace("length = 0.24 ", "length = 0.18 ")
    params.write_text(text.replace("width = 0.14 ", "width = 0.10 "))
    subprocess.run(
        [sys.executable, str(ROBOT_DIR / "generate.py"), "--params", str(params), "--out-dir", str(out)],
        check=True,
        capture_output=True,
    )
    urdf = re.sub(r'(name|link)="([^"]+)"', lambda m: f'{m[1]}="kid_{m[2]}"', (out / "kid.urdf").read_text())
    (out / "kid.urdf").write_text(urdf.replace('<robot name="kid_kid"', '<robot name="kid"'))
    config = (out / "kid.robot.toml").read_text()
    config = re.sub(
        r'^(\w+) = "([^"]+)"', lambda m: m[0] if m[1] == "urdf" else f'{m[1]} = "kid_{m[2]}"', config, flags=re.M
    )
    config = re.sub(
        r"^(\w+) = (-?[0-9.e-]+)",
        lambda m: m[0] if m[1] in ("length", "width") else f"kid_{m[1]} = {m[2]}",
        config,
        flags=re.M,
    )
    (out / "kid.robot.toml").write_text(config)
    (out / "kid.planner.toml").write_text(planner_toml())
    return out / "kid.robot.toml", out / "kid.planner.toml"


def planner_toml() -> str:
    """Step bounds for the kid's narrower soles and the whole-body NLP's body spheres on its frames."""
    from stepopt.wholebody.config import DEFAULT_SPHERES

    lines = [
        "# kid: planner parameters (stepopt plan --config)",
        "[bounds]           # its soles are 0.10 m wide: the feet may come closer than HRP-2's 0.16 m",
        "width_min = 0.13",
        "",
        "[wholebody]",
    ]
    for s in DEFAULT_SPHERES:
        lines += [
            "[[wholebody.spheres]]",
            f'name = "{s.name}"',
            f'frame = "kid_{s.frame}"',
            f"offset = [{', '.join(repr(float(v)) for v in s.offset)}]",
            f"radius = {s.radius}",
            "",
        ]
    return "\n".join(lines)
