"""Which grounding settings keep the style: the model's raw outputs on the evaluation's pairs,
cached once, then grounded again offline with each variant of GroundSettings and scored with
the same classifiers, foot columns and paired error as `umsd eval` / `umsd eval-stream`.

    python benchmarks/ground_ablation.py --model student --variants default,raw,max_hips_drop=0,pole_style=0
    python benchmarks/ground_ablation.py --model teacher --variants default,raw,leg_style=0.3

A variant is `default`, `raw` (the ungrounded output) or `key=value[+key=value...]` over
GroundSettings' fields. Raw outputs are cached under --cache (the student streams each clip
one frame per call at 30 fps with its own grounding off, as `umsd eval-stream --no-ground`;
the teacher samples as `umsd eval --no-ground --root content`), so a variant costs seconds.
Regrounding is `ground_motion` on the whole output, the causal stage the stylizer runs frame
by frame (its default row reproduces the grounded eval rows: SRA, CRA and paired error equal).
Prints one JSON line per variant.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

FPS = 30.0
KEYS = ("sra", "cra", "fmd", "planted_ratio_loco", "slide", "slide_in", "toe_min", "jerk_ratio", "live_toe", "live_hand")


def parse_variant(text: str):
    """'default' | 'raw' | 'k=v+k=v' -> GroundSettings or None (raw)."""
    from umsd_live.model.motion.ground import GroundSettings

    if text == "raw":
        return None
    s = GroundSettings()
    if text == "default":
        return s
    names = {f.name for f in fields(GroundSettings)}
    kw = {}
    for part in text.split("+"):
        k, _, v = part.partition("=")
        if k not in names or not v:
            raise SystemExit(f"ground_ablation: bad variant part {part!r} (want a GroundSettings field=value)")
        kw[k] = float(v)
    return replace(s, **kw)


def transfer_fn(model: str, checkpoint: str | None = None):
    """The model's raw (ungrounded) TransferFn, as the two eval commands build it (checkpoint:
    a student other than the committed one)."""
    if model == "student":
        from umsd_live.runtime.stream import StreamSettings, Stylizer
        from umsd_live.runtime.stream_eval import StreamTransfer

        s = StreamSettings()
        return StreamTransfer(Stylizer.from_checkpoint(checkpoint, settings=replace(s, ground=replace(s.ground, enabled=False))), 0)
    from umsd_live.model.eval.transfer import DEFAULT_GUIDANCE, DEFAULT_STEPS, ModelTransfer, load_model

    net, _, stats = load_model(None)
    return ModelTransfer(net, stats, DEFAULT_STEPS, 0, "content", None, 0, guidance=DEFAULT_GUIDANCE)


def raw_outputs(model: str, cache: Path, ds, pairs, paired, checkpoint: str | None = None,
                example_dataset: str | None = None) -> tuple[list, list, list, list]:
    """(outputs, inputs) on the pairs, then on the paired cases: raw (T, 88) each, cached (keyed
    by the checkpoint file's sha1 and where the paired cases' examples come from)."""
    import hashlib

    from umsd_live.model.eval import evaluate as E

    if checkpoint is None:  # the committed file: keyed by its contents too, so a new commit is not read stale
        from umsd_live.model.net.checkpoint import default_checkpoint_path
        from umsd_live.runtime.stream import student_checkpoint_path

        checkpoint_file = student_checkpoint_path() if model == "student" else default_checkpoint_path()
    else:
        checkpoint_file = Path(checkpoint)
    tag = "_" + hashlib.sha1(Path(checkpoint_file).read_bytes()).hexdigest()[:12]
    ex = "" if example_dataset is None else f"_ex-{example_dataset}"
    path = cache / f"raw_{model}{tag}_{len(pairs)}_{len(paired.cases)}{ex}.npz"
    if not path.exists():
        fn = transfer_fn(model, checkpoint)
        jobs = [(E.centre_crop(ds.features[p.content].vector(), 240), p.style, p.content) for p in pairs]
        jobs += [(x, c.style, c.content) for c, x in zip(paired.cases, paired.inputs)]
        outs = [E._run_transfer(model, fn, x, E._style_input(ds, si, 240), ds.clips[ci], ds.clips[si])
                for x, si, ci in tqdm(jobs, desc=f"{model} raw outputs")]
        cache.mkdir(parents=True, exist_ok=True)
        np.savez(path, **{f"o{k}": o for k, o in enumerate(outs)}, **{f"i{k}": j[0] for k, j in enumerate(jobs)})
    z = np.load(path)
    n = len(pairs)
    outs = [z[f"o{k}"] for k in range(n + len(paired.cases))]
    ins = [z[f"i{k}"] for k in range(n + len(paired.cases))]
    return outs[:n], ins[:n], outs[n:], ins[n:]


def reground(outs: list, ins: list, settings) -> list:
    """Each raw output grounded against its input by evaluate.GroundedTransfer, the eval's own
    wrapper, around a transfer that returns the cached output."""
    from umsd_live.model.eval.evaluate import GroundedTransfer

    if settings is None:
        return list(outs)
    return [GroundedTransfer(lambda *_, o=o: o, settings, FPS)(x, None, None, None) for x, o in zip(ins, outs)]


def blend(outs: list, ins: list, a: float) -> list:
    """Each output's rotations slerped from its input's by a (0: the input, 1: the output), its
    hips height mixed alike, the input's root path: how a score moves along the restyle."""
    from umsd_live.model.motion import quat_np as qn
    from umsd_live.model.motion.features import D_ROT

    res = []
    for x, y in zip(ins, outs):
        T = min(len(x), len(y))
        z = np.array(x[:T], np.float32)
        q = qn.slerp(x[:T, :D_ROT].reshape(T, -1, 4).astype(np.float64), y[:T, :D_ROT].reshape(T, -1, 4).astype(np.float64), a)
        z[:, :D_ROT] = q.reshape(T, -1)
        z[:, D_ROT + 3] = (1 - a) * x[:T, D_ROT + 3] + a * y[:T, D_ROT + 3]
        res.append(z)
    return res


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", choices=("student", "teacher"), default="student")
    p.add_argument("--checkpoint", help="a student checkpoint other than the committed one (--model student)")
    p.add_argument("--variants", default="raw,default")
    p.add_argument("--pairs", type=int, default=64)
    p.add_argument("--paired", type=int, default=24)
    p.add_argument("--paired-examples", metavar="DATASET",
                   help="the paired cases' style examples only from this dataset (dataset-1: another performer)")
    p.add_argument("--blend", type=float, nargs="+", metavar="A",
                   help="also score each variant's outputs slerped from the input by A (0 = the input, 1 = the output)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cache", default=str(Path.home() / ".cache" / "umsd" / "ground_ablation"))
    p.add_argument("--data")
    a = p.parse_args(argv)
    variants = [(v, parse_variant(v)) for v in a.variants.split(",")]
    import torch

    from umsd_live.model.eval import evaluate as E
    from umsd_live.model.eval import metrics as M
    from umsd_live.model.eval import paired as PR
    from umsd_live.model.eval.classifiers import load_or_train
    from umsd_live.model.motion.dataset import load_dataset

    torch.set_num_threads(1)
    ds = load_dataset(a.data, progress=False)
    models = load_or_train(ds, progress=False)
    pairs = E.make_pairs(ds, a.pairs, a.seed)
    ps = PR.PairedSet(PR.make_paired_cases(ds, a.paired, a.seed, a.paired_examples), ds, FPS)
    outs, ins, p_outs, p_ins = raw_outputs(a.model, Path(a.cache), ds, pairs, ps, a.checkpoint, a.paired_examples)
    ref = models.features([E.centre_crop(ds.features[q.reference].vector(), 240) for q in pairs])
    runs = [(name, s, None) for name, s in variants]
    runs += [(name, s, b) for name, s in variants for b in (a.blend or [])]
    for name, s, b in runs:
        mix = (lambda o, i: o) if b is None else (lambda o, i, b=b: blend(o, i, b))  # noqa: E731
        row = E.score_outputs(name, mix(reground(outs, ins, s), ins), pairs, ds, models, ref, inputs=ins)
        out = {"model": a.model, "checkpoint": a.checkpoint, "variant": name, "blend": b}
        out.update({k: None if row.get(k) is None else round(float(row[k]), 3) for k in KEYS})
        out["sra_by_style"] = {k: round(float(v), 1) for k, v in row["sra_by_style"].items()}
        out["sra_by_datasets"] = {k: round(float(v), 1) for k, v in row["sra_by_datasets"].items()}
        out["sra_judgeable"], out["n_judgeable"] = round(row["sra_judgeable"], 1), row["n_judgeable"]
        pr = ps.score([M.world_positions(x) for x in mix(reground(p_outs, p_ins, s), p_ins)])
        out["paired"] = round(pr["paired"], 3)
        out["paired_by_style"] = {k: round(v, 3) for k, v in pr["paired_by_style"].items()}
        print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
