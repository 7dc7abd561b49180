"""Can the evaluation's style classifier credit a dataset-1 style on a dataset-2 performer? A probe
with motion analogies, printed as JSON.

Half the evaluation's pairs restyle a dataset-2 content with a dataset-1 example, and there the
student's SRA is 6 % (docs/eval/README.md, "SRA by where the content and the example come
from"). No real take holds a dataset-2 performer in a dataset-1-only style, so this builds the
nearest thing: an analogy (model/motion/analogy.py: a take A with a styled take S's delta
against a normal take N of the same content, time-aligned by DTW). Two readings:

1. dataset-2's own analogies (N, S: training takes of the content, A: each paired case's
   input) scored by the paired error against the real styled take: how good an analogy is as a
   restyle (1 = copying the input; a second real take: 0.557).
2. dataset-1 analogies on every dataset-2 normal walk and run (the two contents both datasets
   record): N and S are dataset-1's takes, S in each of its styles. The classifier's SRA on
   them: whether the full, time-aligned dataset-1 style on a dataset-2 performer is a style it
   recognises.

    python benchmarks/style_analogy_probe.py [--json OUT]
"""
from __future__ import annotations

import argparse
import collections
import sys

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json")
    p.add_argument("--data")
    a = p.parse_args(argv)
    from umsd_live.model.eval import evaluate as E
    from umsd_live.model.eval import metrics as M
    from umsd_live.model.eval import paired as PR
    from umsd_live.model.eval.classifiers import load_or_train
    from umsd_live.model.motion import pairs as P
    from umsd_live.model.motion.analogy import analogy
    from umsd_live.model.motion.dataset import load_dataset

    ds = load_dataset(a.data, progress=False)
    models = load_or_train(ds, progress=False)
    aligned = P.AlignedPairs.build(ds, "train", progress=False)
    clips = ds.clips
    train = set(ds.indices("train"))
    out: dict = {}

    # 1. dataset-2 analogies scored against the real styled takes
    cases = PR.make_paired_cases(ds, 24, 0)
    ps = PR.PairedSet(cases, ds, ds.fps)
    outs = []
    for c in cases:
        ca, S = clips[c.content], clips[c.target].style
        got = next(((n, s) for n in sorted(train) if clips[n].style == "normal" and clips[n].dataset == ca.dataset
                    and clips[n].content == ca.content for s in aligned.partners.get(n, []) if clips[s].style == S), None)
        outs.append(None if got is None else M.world_positions(analogy(ds, aligned, c.content, *got)))
    r = ps.score(outs)
    out["dataset2_analogies"] = {"cases": int(sum(x is not None for x in outs)), "paired": round(r["paired"], 3),
                                 "paired_by_style": {k: round(float(v), 3) for k, v in r["paired_by_style"].items()},
                                 "second_real_take_paired": round(ps.score_real()["paired"], 3)}

    # 2. dataset-1 styles on dataset-2 walks and runs: does the classifier see the style?
    xs, targets = [], []
    for content in ("walk", "run"):
        normal1 = sorted(i for i in range(len(clips)) if clips[i].dataset == "dataset-1"
                         and clips[i].content == content and clips[i].style == "normal")
        inputs = [i for i in range(len(clips)) if clips[i].dataset == "dataset-2" and clips[i].content == content
                  and clips[i].style == "normal"]
        for n in normal1[:1]:
            for s in aligned.partners.get(n, []):
                for i in inputs:
                    xs.append(E.centre_crop(analogy(ds, aligned, i, n, s), 240))
                    targets.append(clips[s].style)
    pred = models.predict_style(xs)
    hits = collections.defaultdict(list)
    for y, t in zip(pred, targets):
        hits[t].append(y == t)
    d2_styles = {c.style for c in clips if c.dataset == "dataset-2"}
    only1 = [t for t in hits if t not in d2_styles]
    out["dataset1_styles_on_dataset2"] = {
        "analogies": len(xs), "sra": round(100 * float(np.mean([y == t for y, t in zip(pred, targets)])), 1),
        "sra_by_style": {k: round(100 * float(np.mean(v)), 1) for k, v in sorted(hits.items())},
        "sra_dataset1_only_styles": round(100 * float(np.mean([h for t in only1 for h in hits[t]])), 1),
        "dataset1_only_styles": sorted(only1),
        "predicted": dict(collections.Counter(str(y) for y in pred).most_common())}
    from umsd_live.model.eval.evaluate import emit_json

    emit_json(out, a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
