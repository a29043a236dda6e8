"""``pvfc learn``: fit a learned field to demonstrations and write it as an ``.npz``.

    pvfc learn --lasa Angle --out angle.npz [--components 7] [--seed 0]
    pvfc learn --demo my_demos.csv --out mine.npz
    pvfc learn --list

The fit is deterministic (seeded; the same versions on the same machine give the same file
to rounding). Exit codes: 0 written, 2 bad input (one line on stderr; checked before the fit,
the output file's folder included), 4 the file could not be written (one line).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from pvfc.exceptions import DemonstrationError
from pvfc.fields.learned.demos import lasa_names, load_demo_file, load_lasa
from pvfc.fields.learned.model import fit, model_path, save_model

#: largest --seed (NumPy takes any integer >= 0; this keeps it a 64-bit one, as config.MAX_SEED)
MAX_SEED = 2**63 - 1


def add_parser(sub) -> None:
    """Add the ``learn`` subcommand to the ``pvfc`` subparsers."""
    p = sub.add_parser("learn", help="fit a stable learned field to demonstrations (.npz)")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--lasa", metavar="NAME", help="a LASA handwriting shape (see --list)")
    src.add_argument("--demo", metavar="FILE",
                     help="your demonstrations: CSV or NPY with columns demo, t, x1..xd"
                          "[, v1..vd] (metres, seconds)")
    src.add_argument("--list", action="store_true", help="list the LASA shapes")
    p.add_argument("--out", metavar="FIELD.npz", help="the fitted file to write")
    p.add_argument("--components", type=int, default=7, help="Gaussians K (default 7)")
    p.add_argument("--seed", type=int, default=0, help="seed of the initialisation")
    p.add_argument("--rate", type=float, default=None,
                   help="guaranteed decrease V' <= -c V, c as a fraction of the demos' "
                        "median |xdot|/|x| (default: the largest of 0.2, 0.1, 0.05, 0.02 "
                        "that 90 %% of the demonstration samples meet)")
    p.add_argument("--json", action="store_true", help="print the fit's metadata as JSON")


def main(args: argparse.Namespace) -> int:
    """Run ``pvfc learn``; return the exit code (errors raise PvfcError: exit 2)."""
    if args.list:
        print("\n".join(lasa_names()))
        return 0
    if not args.out:
        raise DemonstrationError("pvfc learn: --out FIELD.npz is required")
    if not 0 <= args.seed <= MAX_SEED:
        raise DemonstrationError(f"pvfc learn: --seed {args.seed}: must be an integer from 0 to "
                                 f"{MAX_SEED}")
    from pvfc._outdir import check_output_file  # lazy: `pvfc --help` imports no YAML

    # the file written is FIELD.npz (the suffix added when missing): checked before the fit
    out = check_output_file(model_path(args.out))
    if out != Path(args.out):
        check_output_file(args.out)  # --out FOLDER would write FOLDER.npz beside it: refused
    demos = load_lasa(args.lasa) if args.lasa else load_demo_file(args.demo)
    t0 = time.perf_counter()
    model = fit(demos, n_components=args.components, seed=args.seed, rate=args.rate)
    seconds = time.perf_counter() - t0
    try:
        path = save_model(model, out)
    except OSError as exc:  # after the work: an I/O error (exit 4), nothing left half-written
        raise OSError(exc.errno, f"pvfc learn: cannot write {out}: "
                      f"{exc.strerror or exc}") from None
    info = model.info
    if args.json:
        print(json.dumps({**info, "fit_seconds": seconds, "file": str(path)}, indent=2))
    else:
        print(f"{path}: {info['name']}, {info['n_demos']} demonstrations, "
              f"K = {info['n_components']}, c = {info['c']:.3g} 1/s, fitted in {seconds:.2f} s")
    sys.stdout.flush()
    return 0
