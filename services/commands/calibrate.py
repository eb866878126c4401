"""``stepopt calibrate``: hand-eye calibration of the simulated robot's head camera.

The paper's Fig. 5: a chessboard on the right hand, ``N`` poses in view, Tsai–Lenz
(:func:`stepopt.sim.calibration.calibrate_in_simulation`). One progress line per attempt
goes to stderr (``{"calibration": {"accepted", "wanted", "attempts", "outcome"}}``); stdout
gets a one-line summary, or the result as JSON with ``--format json``. ``--json FILE`` writes
the extrinsic perception loads (``stepopt simulate --calibration FILE``, ``stepopt serve
perception --calibration FILE``; ``stepopt/schemas/extrinsic.schema.json``) with the
calibration's figures and, in simulation, its error against the true mount.
"""

from __future__ import annotations

import argparse
import io
import math
import sys
from pathlib import Path
from typing import Any

from services.commands.output import CommandError, Exit, Parser, emit, epilog, guarded, writable

EXAMPLES = """examples:
  stepopt calibrate --json head_camera.json
  stepopt simulate models/scenes/sim_bar_moved.json --calibration head_camera.json
  stepopt calibrate --mount-error 30 3 --poses 20 --format json"""


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="stepopt calibrate",
        description=(__doc__ or "").split("\n\n")[0].split(": ", 1)[1],
        epilog=epilog(
            Exit.INFEASIBLE,
            Exit.INVALID,
            Exit.OUTPUT,
            extra=(
                "exit 1 here: the calibration failed (a degenerate pose set, too few boards detected: the "
                "message says what to change).\n\n" + EXAMPLES
            ),
        ),
    )
    p.add_argument("--json", metavar="RESULT.json", help="write the extrinsic (the file perception loads)")
    p.add_argument(
        "--format",
        choices=("text", "json"),
        default="text",
        help="stdout: a one-line summary (text, default) or the result as JSON (json)",
    )
    p.add_argument("--poses", type=int, default=18, metavar="N", help="board poses to collect (default 18; >= 3)")
    p.add_argument(
        "--mount-error",
        nargs=2,
        type=float,
        metavar=("MM", "DEG"),
        default=None,
        help="true camera mount error of the simulated robot (default 20 mm, 2 deg)",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed of the poses (default 0)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines on stderr")
    return p


def calibrate(args: argparse.Namespace) -> int:
    """The command, from parsed options; returns the exit code (failures raise)."""
    from services.commands.common import import_pybullet_quietly
    from services.perception import mount_error_of, run_calibration
    from stepopt.perception.errors import CalibrationError

    if args.poses < 3:
        raise CommandError(
            Exit.INVALID, "usage", f"--poses {args.poses}: need at least 3 (15-20 recommended)", "--poses"
        )
    out = writable(args.json, "--json") if args.json else None
    import_pybullet_quietly()
    progress = io.StringIO() if args.quiet else sys.stderr
    try:
        result = run_calibration(mount_error_of(args), args.poses, progress=progress, seed=args.seed)
    except CalibrationError as exc:
        raise CommandError(Exit.INFEASIBLE, "calibration_failed", str(exc)) from None
    if out is not None:
        result.extrinsic.save(Path(out))
    summary: dict[str, Any] = {
        "extrinsic": result.extrinsic.to_json(),
        "error_translation_mm": 1e3 * result.error_translation,
        "error_rotation_deg": math.degrees(result.error_rotation),
        "nominal_error_translation_mm": 1e3 * result.nominal_error_translation,
        "nominal_error_rotation_deg": math.degrees(result.nominal_error_rotation),
        "poses": len(result.collected.samples),
        "attempts": dict(result.collected.outcomes),
    }
    line = (
        f"calibrated from {summary['poses']} poses: error {summary['error_translation_mm']:.1f} mm, "
        f"{summary['error_rotation_deg']:.2f} deg (the URDF's nominal mount: "
        f"{summary['nominal_error_translation_mm']:.1f} mm, {summary['nominal_error_rotation_deg']:.2f} deg)"
        + (f"; extrinsic written to {out}" if out else "")
    )
    emit(line, summary, argparse.Namespace(format=args.format))
    return Exit.OK


def calibrate_main(argv: list[str] | None = None) -> int:
    """Entry point of ``stepopt calibrate``; returns the exit code."""
    return guarded(lambda: calibrate(build_parser().parse_args(argv)))


if __name__ == "__main__":
    sys.exit(calibrate_main())
