"""Metric against training time: a small `umsd eval` of every snapshot of a training run.

    python benchmarks/train_curve.py --run runs/residual [--baseline model/checkpoints/default.pt]
        [--pairs 16] [--paired 14] [--sampling-steps 20] [--json F] [--png docs/eval/residual_curve.png]

Snapshots are copies of the run's last.pt (each holds its step and elapsed_s), under RUN/snaps/.
Each is scored by model.eval.evaluate.evaluate on the same validation pairs and paired cases
(offline, content root, grounded, DDIM-`steps`, guidance as `umsd transfer`): the paired error
ratio overall and per style, liveliness (planted, toe, hand), CRA, SRA, FMD, beside the identity
row and (--baseline) a reference checkpoint scored the same way. Results accumulate in the JSON
(a snapshot already there is not scored again); the PNG plots each metric against training
minutes. Small on purpose (a few minutes per snapshot on the shared 2-core CPU): the full
`umsd eval` of the final checkpoint is the number to quote.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

KEYS = ("paired", "paired_live_planted", "paired_live_toe", "paired_live_hand", "cra", "sra", "fmd")


def score(path: str, ds, models, args) -> dict:
    from umsd_live.model.eval import evaluate as EV
    from umsd_live.model.eval.transfer import DEFAULT_GUIDANCE, ModelTransfer
    from umsd_live.model.net.checkpoint import load_checkpoint

    model, cfg, stats = load_checkpoint(path)
    fn = EV.GroundedTransfer(ModelTransfer(model, stats, args.steps, 0, "content", guidance=DEFAULT_GUIDANCE))
    res = EV.evaluate(ds, models, [("model", fn)], args.pairs, 0, 240, None, False, args.paired)
    rows = {r["name"]: r for r in res["rows"]}
    pick = lambda r: {k: r.get(k) for k in (*KEYS, "paired_by_style")}  # noqa: E731
    obj = torch.load(path, weights_only=True, map_location="cpu")
    return {"path": str(path), "step": int(obj.get("step", 0)), "elapsed_s": float(obj.get("elapsed_s", 0.0)),
            "model": pick(rows["model"]), "identity": pick(rows["identity (content)"])}


def plot(result: dict, png: Path, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    snaps = sorted(result["snapshots"].values(), key=lambda r: r["elapsed_s"])
    if not snaps:
        return
    t = [r["elapsed_s"] / 60 for r in snaps]
    base = result.get("baseline")
    fig, ax = plt.subplots(2, 3, figsize=(14, 7))
    panels = [("paired", "paired error ratio (1 = input; lower is better)"),
              ("paired_live_toe", "liveliness: toe-height spread / input's"),
              ("paired_live_hand", "liveliness: hand swing / input's"),
              ("sra", "SRA %"), ("cra", "CRA %"), ("fmd", "FMD")]
    for a, (k, name) in zip(ax.flat, panels):
        a.plot(t, [r["model"][k] for r in snaps], marker="o", label="this run")
        a.axhline(snaps[0]["identity"][k], color="grey", ls="--", label="identity (input)")
        if base:
            a.axhline(base["model"][k], color="red", ls=":", label="committed default.pt")
        a.set_title(name, fontsize=9)
        a.set_xlabel("training minutes (this run)")
    ax[0, 0].legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=80)
    plt.close(fig)


def main() -> int:
    from umsd_live.model.settings import renamed_flag

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", required=True)
    p.add_argument("--baseline", help="also score this checkpoint (once) as a reference line")
    p.add_argument("--pairs", type=int, default=16)
    p.add_argument("--paired", type=int, default=14)
    p.add_argument("--sampling-steps", dest="steps", type=int, default=20, help="DDIM sampling steps")
    renamed_flag(p, "--steps", "--sampling-steps", dest="steps", type=int)
    p.add_argument("--json", help="default RUN/curve_eval.json")
    p.add_argument("--png", help="default RUN/curve_eval.png")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--only-last", action="store_true", help="score the newest snapshot only")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    from umsd_live.model.eval.classifiers import load_or_train
    from umsd_live.model.motion.dataset import load_dataset

    run = Path(args.run)
    jpath = Path(args.json or run / "curve_eval.json")
    result = json.loads(jpath.read_text()) if jpath.is_file() else {"snapshots": {}}
    result["settings"] = {"pairs": args.pairs, "paired": args.paired, "steps": args.steps}
    ds = load_dataset(progress=False)
    models = load_or_train(ds, progress=False)
    if args.baseline and not result.get("baseline"):
        result["baseline"] = score(args.baseline, ds, models, args)
        jpath.write_text(json.dumps(result, indent=1))
    snaps = sorted((run / "snaps").glob("*.pt"), key=lambda q: q.stat().st_mtime)
    if args.only_last:
        snaps = snaps[-1:]
    for s in snaps:
        if s.name in result["snapshots"]:
            continue
        r = score(str(s), ds, models, args)
        result["snapshots"][s.name] = r
        jpath.write_text(json.dumps(result, indent=1))
        m = r["model"]
        print(f"{s.name}: step {r['step']} {r['elapsed_s'] / 60:.1f} min  " +
              "  ".join(f"{k} {m[k]:.3f}" for k in KEYS if m[k] is not None), flush=True)
    plot(result, Path(args.png or run / "curve_eval.png"), f"{run.name}: small eval ({args.pairs} pairs, "
         f"{args.paired} paired cases, DDIM-{args.steps}) against training time")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
