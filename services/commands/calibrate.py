"""``stepopt calibrate [--json RESULT.json] [--poses N] [--mount-error MM DEG] [--seed S]``.

The hand-eye calibration of the simulated robot's head camera (paper, Fig. 5): a
chessboard on the right hand, ``N`` poses in view, Tsai–Lenz
(:func:`stepopt.sim.calibration.calibrate_in_simulation`). One progress line per attempt
goes to stderr (``{"calibration": {"accepted", "wanted", "attempts", "outcome"}}``); the
result is printed on stdout and, with ``--json``, written to the file perception loads
(``stepopt simulate --calibration RESULT.json``, ``stepopt serve perception --calibration``):
the extrinsic (``stepopt/schemas/extrinsic.schema.json``) with the calibration's figures, in
simulation its error against the true mount.

Exit codes: 0 calibrated, 1 the calibration failed (a degenerate pose set, too few boards
detected: the message says what to change), 2 bad options.
"""

from __future__ import annotations

import argparse
import io
import json
import math
import sys
from pathlib import Path

from services.commands.output import error
from stepopt.perception.errors import PerceptionError


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="stepopt calibrate", description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("--json", metavar="RESULT.json", help="write the extrinsic (the file perception loads)")
    p.add_argument("--poses", type=int, default=18, metavar="N", help="board poses to collect (default 18)")
    p.add_argument("--mount-error", nargs=2, type=float, metavar=("MM", "DEG"), default=None,
                   help="true camera mount error of the simulated robot (default 20 mm, 2 deg)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the poses (default 0)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return p


def calibrate_main(argv: list[str] | None = None) -> int:
    """Entry point of ``stepopt calibrate``; returns the exit code."""
    args = build_parser().parse_args(argv)
    from services.perception import mount_error_of, run_calibration

    if args.poses < 3:
        return error({"error": {"code": "usage", "field": "--poses",
                                "message": f"--poses {args.poses}: need at least 3 (15-20 recommended)"}}, 2)
    progress = io.StringIO() if args.quiet else sys.stderr
    try:
        result = run_calibration(mount_error_of(args), args.poses, progress=progress, seed=args.seed)
    except PerceptionError as exc:
        return error({"error": {"code": "calibration_failed", "message": str(exc)}}, 1)
    doc = result.extrinsic.to_json()
    if args.json:
        result.extrinsic.save(Path(args.json))
    summary = {"extrinsic": doc, "error_translation_mm": 1e3 * result.error_translation,
               "error_rotation_deg": math.degrees(result.error_rotation),
               "nominal_error_translation_mm": 1e3 * result.nominal_error_translation,
               "nominal_error_rotation_deg": math.degrees(result.nominal_error_rotation),
               "poses": len(result.collected.samples), "attempts": dict(result.collected.outcomes)}
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(calibrate_main())
