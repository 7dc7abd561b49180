"""Does a restyle keep what the performer does? Gestures, strikes, dances through the student.

The evaluation's pairs are mostly walks and runs; a VTuber mostly gestures. Restyling a normal
take as `normal` asks for the take back (the dcc case: nothing to add), so what the output moves
there is the model rewriting the performer's motion, not style. Other styles move the body by
design, but a punch must stay a punch: its guard up, its strikes where they were.

Per clip (default: every validation clip whose style is `normal`, one per content; or the paths
given), per style (default: normal, old, proud, tired):
  - hands_cm: the hands' mean distance from the input's, in the body frame (the Hips' ground
    projection at the origin, facing +Z: the path and heading do not count), cm;
  - body_cm: the same over every joint;
  - hands_dy_cm: the hands' median height change, output minus input;
  - elbow_deg: the lower arms' median local rotation change;
  - leg_jumps: with --jumps, the frames where a knee, ankle or toe moves more than 10 cm past
    what both the input and the ungrounded output move at that frame (what the grounding stage
    adds: a knee swung round a raised leg), and the worst such excess (cm).
Summaries: the mean over locomotion clips and over the others, per style.

    python benchmarks/content_hold_probe.py [--checkpoint CKPT] [--json docs/eval/content_hold_probe.json]
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
LOCOMOTION = ("walk", "run", "dash", "walk-back", "walk-left", "walk-right", "walk-turn-left", "walk-turn-right")


def default_clips(data: Path) -> list[tuple[str, str]]:
    """(path, content) of the validation split's normal-style clips, the first take per content."""
    from umsd_live.model.motion.dataset import parse_name, split_of

    seen, out = set(), []
    for f in sorted(data.glob("bandai/dataset-*/*.bvh")):
        dataset, content, style, _, take = parse_name(f.name)
        if style != "normal" or split_of(dataset, content, style, take) != "val" or content in seen:
            continue
        seen.add(content)
        out.append((str(f), content))
    return out


def hold(inp, out) -> dict:
    from umsd_live.model.eval.metrics import HAND_JOINTS, body_frame, hand_hold
    from umsd_live.model.motion import quat_np as qn
    from umsd_live.model.motion.skeleton import JOINTS

    T = min(inp.num_frames, out.num_frames)
    pi, po = inp.positions()[:T], out.positions()[:T]
    elbows = [JOINTS.index("LowerArm_L"), JOINTS.index("LowerArm_R")]
    d = np.linalg.norm(body_frame(po) - body_frame(pi), axis=-1)  # (T, J)
    w = np.abs(np.clip(qn.mul(qn.conj(inp.rot[:T, elbows]), out.rot[:T, elbows])[..., 0], -1, 1))
    return {"hands_cm": round(hand_hold(po, pi), 1), "body_cm": round(float(d.mean()), 1),
            "hands_dy_cm": [round(float(np.median(po[:, j, 1] - pi[:, j, 1])), 1) for j in HAND_JOINTS],
            "elbow_deg": [round(float(np.degrees(np.median(2 * np.arccos(w[:, k])))), 0) for k in (0, 1)]}


def leg_jumps(inp, out, raw) -> dict:
    from umsd_live.model.eval.metrics import leg_jump_excess

    past = leg_jump_excess(out.positions(), inp.positions(), raw.positions())
    return {"leg_jumps": int((past > 10.0).sum()), "leg_jump_worst_cm": round(float(past.max()), 1)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("clips", nargs="*", help="BVH files (default: the validation split's normal takes, one per content)")
    p.add_argument("--styles", default="normal,old,proud,tired")
    p.add_argument("--checkpoint", default=None)
    p.add_argument("--no-ground", action="store_true")
    p.add_argument("--jumps", action="store_true", help="also count the grounding's leg jumps (runs every clip twice)")
    p.add_argument("--json")
    a = p.parse_args(argv)
    import torch
    from tqdm import tqdm

    from umsd_live.model.eval.evaluate import emit_json
    from umsd_live.model.motion.dataset import parse_name
    from umsd_live.model.motion.ground import GroundSettings
    from umsd_live.model.motion.reader import read_canonical
    from umsd_live.runtime.stream import StreamSettings, Stylizer
    from umsd_live.runtime.stream_cli import stream_clip

    torch.set_num_threads(1)
    data = Path(os.environ.get("UMSD_DATA") or Path(__file__).resolve().parents[2] / "shared" / "data")
    clips = [(c, parse_name(Path(c).name)[1] if Path(c).name.startswith("dataset-") else Path(c).stem)
             for c in a.clips] if a.clips else default_clips(data)
    sty = Stylizer.from_checkpoint(a.checkpoint, settings=StreamSettings(ground=GroundSettings(enabled=not a.no_ground)))
    raw = Stylizer.from_checkpoint(a.checkpoint, settings=StreamSettings(ground=GroundSettings(enabled=False))) \
        if a.jumps else None
    styles = a.styles.split(",")
    res = {"checkpoint": a.checkpoint or "model/checkpoints/student.pt", "clips": {}}
    for path, content in tqdm(clips, desc="clips"):
        mo = read_canonical(path)
        row = {"content": content}
        for s in styles:
            out = stream_clip(sty, sty.init_state(style=s), mo)
            row[s] = hold(mo, out)
            if raw is not None:
                row[s].update(leg_jumps(mo, out, stream_clip(raw, raw.init_state(style=s), mo)))
        res["clips"][Path(path).stem] = row
    summary = {}
    for group, pick in (("locomotion", True), ("other", False)):
        rows = [r for r in res["clips"].values() if (r["content"] in LOCOMOTION) == pick]
        summary[group] = {"clips": len(rows), **{s: {k: round(float(np.mean([r[s][k] for r in rows])), 2)
                                                     for k in ("hands_cm", "body_cm")} for s in styles}} if rows else {}
        if rows and raw is not None:
            for s in styles:
                summary[group][s]["leg_jumps"] = int(sum(r[s]["leg_jumps"] for r in rows))
    res["summary"] = summary
    emit_json(res, a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
