"""Unseen styles: a student trained without some styles, asked for them from example clips alone.

    python benchmarks/unseen_styles.py --checkpoint held=runs/uH_s/export.pt --checkpoint seen=runs/uC_s/export.pt \
        --styles angry,proud,sad --also chimpira,giant,happy

Issue "style a person recognises", item 5. A run trained with `--hold-out-styles` (umsd train,
then umsd distill from that teacher) has never seen a clip of those styles. Here it streams
(`umsd eval-stream`'s default settings: K = 2, hop 1, causal, grounding on) a normal take of a
content into each held-out style, with an example clip of that style of another content, and
is scored against a real take of the same content in that style.

Cases. Dataset-1 records each of its ten grid contents once in every style: for every target
style S and every content c with a dataset-1 normal take and an S take, the input is the
normal take, the target the S take (time-aligned by the paired measure's DTW,
model/eval/paired.py), the example another S clip drawn with a fixed seed. dataset-1's own
styles have no second take, so there is no "real" row. Every clip of a held-out style is
unseen by the held-out run, whatever its split.

Columns, per model and per target style: SRA (the eval's style classifier, trained on every
style's training clips, names S), CRA (its content classifier names c) and the paired error
ratio (1.0 = the unchanged input). The identity row is the input itself. --also adds styles the
held-out run did see, so its numbers on seen and unseen styles sit side by side.
Prints one JSON line per model.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace

import numpy as np
from tqdm import tqdm

FPS = 30.0
DATASET = "dataset-1"


def style_cases(ds, styles: list[str], seed: int = 0) -> list:
    """PairedCase per (style, content) of DATASET with a normal take and a take of the style."""
    from umsd_live.model.eval.paired import PairedCase

    rng = np.random.default_rng(seed)
    takes: dict[tuple[str, str], list[int]] = {}
    for i, c in enumerate(ds.clips):
        if c.dataset == DATASET:
            takes.setdefault((c.content, c.style), []).append(i)
    cases = []
    for s in styles:
        own = sorted(i for (c, st), v in takes.items() if st == s for i in v)
        if not own:
            raise SystemExit(f"unseen_styles: no {DATASET} clip of style {s!r}")
        for c in sorted({ds.clips[i].content for i in own}):
            if (c, "normal") not in takes:
                continue
            ex = [i for i in own if ds.clips[i].content != c] or own
            cases.append(PairedCase(takes[(c, "normal")][0], ex[int(rng.integers(len(ex)))], takes[(c, s)][0], -1))
    return cases


def score(name: str, outs: list[np.ndarray], ps, ds, models, groups: dict | None = None) -> dict:
    """Outputs (T, 88) of ps.cases -> SRA / CRA / paired, overall, per target style and per
    group of styles (groups: name -> styles; the held-out ones and --also)."""
    from umsd_live.model.eval import metrics as M
    from umsd_live.model.eval import paired as PR

    styles = np.array(ps.styles)
    pred_s = np.array(models.predict_style(outs))
    pred_c = np.array(models.predict_content(outs))
    contents = np.array([ds.clips[c.content].content for c in ps.cases])
    ratio = np.array([PR.paired_ratio(M.body_frame(M.world_positions(o)), M.body_frame(p), a)[0]
                      for o, p, a in zip(outs, ps.in_pos, ps.aligned)])  # (cases,) paired.PairedSet's ratio

    def cols(k):
        return {"n": int(k.sum()), "sra": 100.0 * float((pred_s[k] == styles[k]).mean()),
                "cra": 100.0 * float((pred_c[k] == contents[k]).mean()), "paired": float(ratio[k].mean())}

    row = {"model": name, **cols(np.ones(len(outs), bool))}
    row["by_style"] = {s: cols(styles == s) for s in dict.fromkeys(ps.styles)}
    row["groups"] = {g: cols(np.isin(styles, m)) for g, m in (groups or {}).items() if np.isin(styles, m).any()}
    return _rounded(row)


def _rounded(x):
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    return round(x, 3) if isinstance(x, float) else x


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", action="append", default=[], metavar="NAME=PATH",
                   help="a student to score (repeatable); PATH alone names it by its file")
    p.add_argument("--styles", default="angry,proud,sad", help="the held-out styles")
    p.add_argument("--also", default="", help="styles the held-out run saw, scored beside them")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--data")
    a = p.parse_args(argv)
    import torch

    from umsd_live.model.eval import evaluate as E
    from umsd_live.model.eval import paired as PR
    from umsd_live.model.eval.classifiers import load_or_train
    from umsd_live.model.motion.dataset import held_styles, load_dataset
    from umsd_live.runtime.stream import StreamSettings, Stylizer
    from umsd_live.runtime.stream_eval import StreamTransfer

    torch.set_num_threads(1)
    held, also = held_styles(a.styles), held_styles(a.also)
    ds = load_dataset(a.data, progress=False)
    models = load_or_train(ds, progress=False)
    ps = PR.PairedSet(style_cases(ds, held + also, a.seed), ds, FPS)
    meta = {"held_out": held, "also": also, "cases": len(ps.cases)}
    groups = {"held_out": held, "also": also}
    print(json.dumps({**score("identity", [np.asarray(x, np.float32) for x in ps.inputs], ps, ds, models, groups),
                      **meta}), flush=True)
    for spec in a.checkpoint:
        name, _, path = spec.rpartition("=")
        obj = torch.load(path, weights_only=True)
        trained_without = sorted(obj.get("distill", {}).get("hold_out_styles") or [])
        fn = StreamTransfer(Stylizer.from_checkpoint(path, settings=replace(StreamSettings())), a.seed)
        outs = [E._run_transfer(name or path, fn, x, E._style_input(ds, c.style, 240), ds.clips[c.content],
                                ds.clips[c.style])
                for c, x in tqdm(list(zip(ps.cases, ps.inputs)), desc=name or path)]
        print(json.dumps({**score(name or path, outs, ps, ds, models, groups), "checkpoint": path,
                          "trained_without": trained_without, **meta}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
