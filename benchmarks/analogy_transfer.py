"""Does a style example from another performer move the style onto the performer? Streaming
students scored against motion analogies, printed as JSON.

The case a user meets: the performer on stage is dataset-2's, the example clip dataset-1's, in
a style dataset-2 may never record. No real take answers it; the analogy does
(model/motion/analogy.py: the performer's take with the example dataset's styled take's delta
against its normal take of the same content, time-aligned by DTW). For each dataset-2
validation normal walk and run, and each style dataset-1 records for that content (where
dataset-1's normal take is within the transfer pairs' warp of the input: the walk; its run
is a third of dataset-2's length):

- input: the dataset-2 take (validation: never a training content);
- example: a dataset-1 clip of the style of another content (validation split first), as
  `umsd stream --style CLIP.bvh` would get it;
- target: the analogy of the input with dataset-1's styled take of the content.

Scores, per checkpoint (runtime defaults, grounded, K = 2):
- analogy ratio: the paired measure's pose error (model/eval/paired.py, body frame, body
  heights) of the output against the analogy, over the input's own error against it
  (1 = copying the input; lower is nearer the example's style delta);
- SRA: the evaluation's style classifier on the output (the same reading as umsd eval's).
Both overall and on the styles only dataset-1 records.

    python benchmarks/analogy_transfer.py --checkpoint model/checkpoints/student.pt runs/X/export.pt [--json OUT]
"""
from __future__ import annotations

import argparse
import sys

import numpy as np


def cases(ds, aligned):
    """[(input clip, example clip, analogy (T, 88), style, (n, s))] (module docstring)."""
    from umsd_live.model.motion.analogy import analogy
    from umsd_live.model.motion.sampler import MAX_WARP

    clips = ds.clips
    length = lambda i: int(ds.offsets[i + 1] - ds.offsets[i])  # noqa: E731
    out = []
    for content in sorted({c.content for c in clips if c.dataset == "dataset-1"} &
                          {c.content for c in clips if c.dataset == "dataset-2"}):
        inputs = [i for i in ds.indices("val") if clips[i].dataset == "dataset-2" and clips[i].content == content
                  and clips[i].style == "normal"]
        normal = [i for i in ds.indices("train") if clips[i].dataset == "dataset-1" and clips[i].content == content
                  and clips[i].style == "normal"]
        for n in normal[:1]:
            # the analogies' own rule (analogy.cross_triples): a reference take within the transfer
            # pairs' warp of the input, else the target loses the gait's phase (dataset-1's run)
            near = [a for a in inputs if 1 / MAX_WARP <= length(n) / length(a) <= MAX_WARP]
            for s in aligned.partners.get(n, []):
                S = clips[s].style
                ex = sorted((i for i in range(len(clips)) if clips[i].dataset == "dataset-1" and clips[i].style == S
                             and clips[i].content != content),
                            key=lambda i: (clips[i].split != "val", i))
                if not ex:
                    continue
                out += [(a, ex[0], analogy(ds, aligned, a, n, s), S, (n, s)) for a in near]
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--checkpoint", nargs="+", required=True)
    p.add_argument("--json")
    p.add_argument("--data")
    p.add_argument("--example", choices=("clip", "analogy"), default="clip",
                   help="clip: a dataset-1 clip of the style (the default); analogy: a dataset-2 training normal "
                        "take of the content with the same dataset-1 delta (what a style bank could hold)")
    a = p.parse_args(argv)
    import torch
    from tqdm import tqdm

    from umsd_live.model.eval import evaluate as E
    from umsd_live.model.eval import metrics as M
    from umsd_live.model.eval import paired as PR
    from umsd_live.model.eval.classifiers import load_or_train
    from umsd_live.model.motion import pairs as P
    from umsd_live.model.motion.dataset import load_dataset
    from umsd_live.runtime.stream import Stylizer
    from umsd_live.runtime.stream_eval import StreamTransfer

    torch.set_num_threads(1)
    ds = load_dataset(a.data, progress=False)
    models = load_or_train(ds, progress=False)
    aligned = P.AlignedPairs.build(ds, "train", progress=False)
    cs = cases(ds, aligned)
    d2_styles = {c.style for c in ds.clips if c.dataset == "dataset-2"}
    only1 = np.array([c[3] not in d2_styles for c in cs])
    examples = [ds.style_pos[int(ds.offsets[c[1]]):int(ds.offsets[c[1] + 1])] for c in cs]
    if a.example == "analogy":
        from umsd_live.model.motion.analogy import analogy
        from umsd_live.model.motion.features import local_positions

        for k, (i, _, _, _, (n, s)) in enumerate(cs):
            src = next(j for j in ds.indices("train") if ds.clips[j].dataset == ds.clips[i].dataset
                       and ds.clips[j].content == ds.clips[i].content and ds.clips[j].style == "normal")
            x = torch.from_numpy(analogy(ds, aligned, src, n, s).astype(np.float64))
            rot = x[:, :84].reshape(-1, 21, 4)
            pos = local_positions(rot / rot.norm(dim=-1, keepdim=True), x[:, 87])  # (T, J, 3) the example's style input
            examples[k] = pos.reshape(len(x), 63).float().numpy()
    body = lambda x: M.body_frame(M.world_positions(x))  # noqa: E731
    styles = np.array([c[3] for c in cs])
    t_hit = np.array(models.predict_style([E.centre_crop(c[2], 240) for c in cs])) == styles
    result = {"cases": len(cs), "dataset1_only_cases": int(only1.sum()), "example": a.example,
              "analogy_targets": {"sra": round(100 * float(t_hit.mean()), 1),
                                  "sra_dataset1_only": round(100 * float(t_hit[only1].mean()), 1)},
              "checkpoints": {}}
    for ck in a.checkpoint:
        fn = StreamTransfer(Stylizer.from_checkpoint(ck), 0)
        ratios, outs = [], []
        for (i, _, target, _, _), spos in tqdm(list(zip(cs, examples)), desc=ck, unit="case", leave=False):
            x = ds.motion[int(ds.offsets[i]):int(ds.offsets[i + 1])]
            y = fn(x, spos)
            ratios.append(PR.paired_ratio(body(y), body(x), body(target))[0])
            outs.append(E.centre_crop(y, 240))
        pred = np.array(models.predict_style(outs))
        hit = pred == styles
        ratios = np.array(ratios)
        result["checkpoints"][ck] = {
            "analogy_ratio": round(float(ratios.mean()), 3),
            "analogy_ratio_dataset1_only": round(float(ratios[only1].mean()), 3),
            "sra": round(100 * float(hit.mean()), 1), "sra_dataset1_only": round(100 * float(hit[only1].mean()), 1),
            "analogy_ratio_by_style": {S: round(float(ratios[[c[3] == S for c in cs]].mean()), 3)
                                       for S in sorted({c[3] for c in cs})}}
    from umsd_live.model.eval.evaluate import emit_json

    emit_json(result, a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
