"""`umsd retarget IN.bvh --to PROFILE --out OUT.bvh [--from PROFILE] [--map FILE]`

Retargets a BVH of any humanoid rig onto a profile (canonical, cmu31, mt19, vrm) or onto the
skeleton of another BVH file (`--to their_rig.bvh`). The source map is taken from `--map`,
`--from`, a profile whose joint names the file has, or the guesser, in that order; the
summary printed says which, and `--print-map` writes it as an editable TOML map file.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass

from umsd_live.model.motion.bvh import BvhError, read_bvh, write_bvh
from umsd_live.model.motion.fk import bvh_positions
from umsd_live.model.motion.skeleton import SkeletonError

from umsd_live.model.settings import add_flags, setting

from .profiles import profile_names


@dataclass(frozen=True)
class RetargetSettings:
    """`umsd retarget`'s arguments, one per field (model/settings.py)."""

    input: str | None = setting(None, positional=True, help="source BVH file")
    to: str | None = setting(None, metavar="PROFILE", help=f"target profile ({', '.join(profile_names())}) "
                             "or a BVH file whose skeleton to retarget onto")
    out: str | None = setting(None, metavar="OUT.bvh", help="where to write the retargeted BVH")
    source: str | None = setting(None, flag="--from", metavar="PROFILE", help="source profile (default: from the "
                                 "joint names, else guessed from names and hierarchy)")
    map: str | None = setting(None, metavar="FILE", help="joint map (TOML or JSON: role = \"joint name\"; "
                              "roles are canonical or Unity names) overriding the guess")
    rest_frame: int | None = setting(None, metavar="N", help="use frame N (the performer standing) as "
                                     "the source rest pose, for rigs whose zero pose is not a T-pose")
    png: str | None = setting(None, metavar="PATH", help="also draw frame --frame on both skeletons side by side")
    frame: int | None = setting(None, help="frame for --png (default: the middle one)")
    print_map: bool = setting(False, action="store_true", help="print the source joint map as TOML and stop")
    quiet: bool = setting(False, action="store_true", help="print nothing but errors")
    floor_y: float = setting(0.0, help="the floor the feet are grounded on (cm, default 0)")
    no_ground: bool = setting(False, action="store_true", help="leave the height as the root scale made it")


SETTINGS = RetargetSettings


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_flags(p, RetargetSettings, toml=False)


def run(args: argparse.Namespace) -> int:
    from .api import retarget_bvh, source_rig

    try:
        m = read_bvh(args.input)
        if args.print_map:
            _, rm, notes = source_rig(m, args.source, args.map, args.rest_frame)
            sys.stdout.write(rm.as_toml())
            for n in notes:
                print(f"# note: {n}")
            return 0
        if not args.to or not args.out:
            print("umsd retarget: --to and --out are required (or --print-map)", file=sys.stderr)
            return 2
        res = retarget_bvh(m, args.to, args.source, args.map, args.rest_frame,
                           None if args.no_ground else args.floor_y)
        write_bvh(args.out, res.motion)
        if args.png:
            _draw(args.png, m, res, args.frame)
    except KeyError as e:  # unknown profile names
        print(f"umsd retarget: {e.args[0]}", file=sys.stderr)
        return 2
    except (BvhError, SkeletonError, ValueError, OSError) as e:
        print(f"umsd retarget: {e}", file=sys.stderr)
        return 2
    if not args.quiet:
        print(f"source: {args.input} ({m.skeleton.num_joints} joints, {m.num_frames} frames, {m.fps:.4g} fps)")
        print(res.summary())
        print(f"wrote {args.out} ({res.motion.skeleton.num_joints} joints, {res.motion.num_frames} frames)")
        if args.png:
            print(f"wrote {args.png}")
    return 0


def _draw(path: str, m, res, frame: int | None) -> None:
    from pathlib import Path

    from .plot import rig_panel, side_by_side_png

    f = m.num_frames // 2 if frame is None else frame
    if not 0 <= f < m.num_frames:
        raise ValueError(f"--frame {f} outside 0..{m.num_frames - 1}")
    src = bvh_positions(m)[f].numpy()
    tgt = bvh_positions(res.motion)[f].numpy()
    plan = res.plan
    side_by_side_png(path, [
        rig_panel(f"source: {Path(m.path).name}\n{plan.src.num_joints} joints ({res.role_map.source})",
                  plan.src, src),
        rig_panel(f"retargeted: {plan.tgt.name}\n{plan.tgt.num_joints} joints, scale {plan.scale:.3g}",
                  plan.tgt, tgt),
    ], suptitle=f"frame {f}: filled = mapped joints, hollow = folded / kept at rest")
