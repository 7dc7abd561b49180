"""Evaluate any transfer function on validation transfer pairs (paper 4.2), and `umsd eval`.

A transfer function maps (content (T, 88) raw motion, style (S, 63) raw style positions,
content ClipInfo, style ClipInfo) -> output (T', 88) raw motion. The model (offline or
streaming), the identity baseline and the copy-the-style-clip baseline all take that form,
so they are scored by the same code on the same pairs.

Pairs (`make_pairs`, deterministic): content = a validation clip (cycling through all of
them); target style = another style with validation clips, uniformly; style example = a
validation clip of the target style and, where one exists, of another content, so copying
the style clip cannot score on CRA.

Scoring per pair k, with the style clip's style s_k and the content clip's content c_k:
  - CRA: content classifier(output) == c_k;  SRA: style classifier(output) == s_k;
  - FMD / KMD: output features vs a reference set R with R_k a real validation clip of
    style s_k other than the style example (taken in turn). So FMD is measured against
    real clips of the TARGET style, with the outputs' style mix. It does not ask for the
    content (CRA does): the copy baseline outputs real clips of the target style and so
    sits near the floor, while the identity baseline pays for its wrong style. (A
    content-matched reference was tried first: the features carry more content than style,
    so the identity baseline then beat real clips of the target style.)
  - Diversity over the outputs; foot skate (cm/s) and jerk (m/s^3) on world positions;
  - grounding, each output against its content clip (metrics.foot_stats, pooled over pairs by
    frames): planted ratio (all pairs and the locomotion contents alone), foot slide (cm/s)
    over the toe-frames where the input's toe is planted, for the output and the input, the
    lowest toe relative to the input's toe level (min and median over outputs), the jerk
    ratio output / input, and liveliness (toe height and hand swing spread, output / input,
    on locomotion pairs);
  - paired error (model/eval/paired.py) on its own cases: dataset-2 normal takes restyled
    into each dataset-2 style and compared with a real take of that content in that style,
    balanced over the styles (`--paired N`, default 24). The transfers run on those cases
    too, uncropped (dataset-2 takes are at most 414 frames), since the alignment anchors the
    takes' ends.
The "real" row scores real validation clips: CRA / SRA there are the classifiers' own
accuracy on all validation clips; its FMD / KMD compare a second draw of real clips of the
target styles with R (the sampling floor: where a style has one validation clip both draws
hold it, so the floor is a lower bound). Its grounding columns score each clip against itself
(ratios 1.0; the slide and lowest toe of real motion), and its paired columns a second real
take of each case's target, aligned the same way (the "about 0.6" of DESIGN.md 7).

Grounding of the model rows: `umsd eval` wraps the model's transfer in GroundedTransfer,
which decodes the output, runs model.motion.ground.ground_motion against the content clip (the
stage after the model in the runtime, DESIGN.md 4) and encodes the result back, so the rows
score what a user gets; `--no-ground` scores the network's raw output. The model-root row is
never grounded (the stage holds the performer's root path, which that row leaves).

All clips are centre-cropped to max_frames (default 240, 8 s) so that one long dance does
not dominate run time; the classifiers pool over time, so scores do not depend on length.
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np
from tqdm import tqdm

from umsd_live.model.settings import add_flags, setting

from . import metrics as M
from . import paired as PR
from .classifiers import EvalModels
from .transfer import DEFAULT_STEPS, ROOT_MODES

TransferFn = Callable[[np.ndarray, np.ndarray, object, object], np.ndarray]
FPS = 30.0  # the dataset's (and the model's) rate
COLUMNS = [("fmd", "FMD", "{:.2f}"), ("fmd_std", "FMD+-", "{:.2f}"), ("kmd", "KMD", "{:.3f}"), ("diversity", "Div", "{:.2f}"),
           ("cra", "CRA%", "{:.1f}"), ("sra", "SRA%", "{:.1f}"), ("sra_judgeable", "SRA judg.%", "{:.1f}"),
           ("foot_skate", "skate cm/s", "{:.2f}"),
           ("jerk", "jerk m/s3", "{:.1f}"), ("seam_jerk", "seam", "{:.2f}"), ("sec_per_pair", "s/pair", "{:.2f}")]
# the grounding table (metrics.pool_foot_stats) and the paired one's liveliness (paired.PairedSet.score)
GROUND_COLUMNS = [("planted_ratio", "plant", "{:.2f}"), ("planted_ratio_loco", "plant loco", "{:.2f}"),
                  ("slide", "slide cm/s", "{:.2f}"), ("slide_in", "input's", "{:.2f}"),
                  ("toe_min", "toe min cm", "{:.2f}"), ("toe_median", "toe med cm", "{:.2f}"),
                  ("jerk_ratio", "jerk x", "{:.2f}"), ("live_toe", "live toe", "{:.2f}"),
                  ("live_hand", "live hand", "{:.2f}"), ("tilt_p99", "tilt99 deg", "{:.1f}")]
PAIRED_LIVE_COLUMNS = [("paired_live_planted", "live plant", "{:.2f}"), ("paired_live_toe", "live toe", "{:.2f}"),
                       ("paired_live_hand", "live hand", "{:.2f}")]


@dataclass
class Pair:
    content: int  # dataset clip index of the content input
    style: int  # dataset clip index of the style example
    reference: int  # real validation clip of the target style (not the style example if possible)
    floor: int  # another real clip of the target style, for the "real" row

    def describe(self, ds) -> dict:
        c, s = ds.clips[self.content], ds.clips[self.style]
        name = lambda i: ds.clips[i].path.rsplit("/", 1)[-1]  # noqa: E731
        return {"content_clip": name(self.content), "style_clip": name(self.style),
                "reference_clip": name(self.reference), "content": c.content, "source_style": c.style,
                "target_style": s.style, "style_content": s.content,
                "reference_matches_content": ds.clips[self.reference].content == c.content}


def make_pairs(ds, n: int, seed: int = 0) -> list[Pair]:
    """n deterministic validation transfer pairs (cycling through the validation clips)."""
    val = sorted(ds.indices("val"))
    if len(val) < 2:
        raise ValueError(f"need at least 2 validation clips for transfer pairs, have {len(val)}")
    rng = np.random.default_rng(seed)
    order = [val[i] for i in rng.permutation(len(val))]
    by_style: dict[str, list[int]] = {}
    for i in val:
        by_style.setdefault(ds.clips[i].style, []).append(i)
    turn: dict[str, int] = {}
    pairs: list[Pair] = []
    for k in range(n):
        c = order[k % len(order)]
        cc = ds.clips[c]
        others = sorted(s for s in by_style if s != cc.style)
        if not others:
            raise ValueError("validation split holds one style only: no transfer pairs possible")
        s = others[int(rng.integers(0, len(others)))]
        pool = [i for i in by_style[s] if ds.clips[i].content != cc.content] or by_style[s]
        style_clip = pool[int(rng.integers(0, len(pool)))]
        # reference: real clips of the target style other than the style example (a style
        # with one validation clip has only the example itself), taken in turn so that all
        # of that style's clips appear
        ref_pool = [i for i in by_style[s] if i != style_clip] or [style_clip]
        ref = ref_pool[turn.get(s, 0) % len(ref_pool)]
        turn[s] = turn.get(s, 0) + 1
        floor_pool = [i for i in ref_pool if i != ref] or [ref]
        floor = floor_pool[int(rng.integers(0, len(floor_pool)))]
        pairs.append(Pair(c, style_clip, ref, floor))
    return pairs


def centre_crop(x: np.ndarray, max_frames: int) -> np.ndarray:
    if max_frames <= 0 or x.shape[0] <= max_frames:
        return x
    s = (x.shape[0] - max_frames) // 2
    return x[s:s + max_frames]


def identity_transfer(content: np.ndarray, style_pos: np.ndarray, content_info, style_info) -> np.ndarray:
    """Baseline: the output is the content input (no style at all)."""
    return content


def copy_style_transfer(ds, max_frames: int = 240) -> TransferFn:
    """Baseline: the output is the style example clip's own motion (all style, wrong content)."""
    index = {c.path: i for i, c in enumerate(ds.clips)}

    def fn(content, style_pos, content_info, style_info):
        return centre_crop(ds.features[index[style_info.path]].vector(), max_frames)

    return fn


def motion_of(x: np.ndarray, fps: float = FPS):
    """Raw motion vector (T, 88) -> a Motion from the origin facing +Z (as world_positions)."""
    from umsd_live.model.motion.features import D_ROT, MotionFeatures, decode

    x = np.asarray(x, dtype=np.float64)
    rot = x[:, :D_ROT].reshape(len(x), -1, 4)
    rot = rot / np.maximum(np.linalg.norm(rot, axis=-1, keepdims=True), 1e-8)
    return decode(MotionFeatures(rot, x[:, D_ROT:].copy(), 0.0, np.zeros(2), fps))


class GroundedTransfer:
    """A TransferFn whose output is grounded against the content clip before scoring.

    Both clips are decoded from the same start pose (the origin facing +Z), so the content's
    plants and the output's feet share one world frame (with the content root they travel the
    same path), and model.motion.ground.ground_motion (the runtime's causal stage, run over the
    whole clip) grounds the output against the content. Body limits are left off: they act only
    on extrapolated strength (> 1), and these rows run at full strength 1. The module is
    imported at the first call.
    """

    def __init__(self, fn: TransferFn, settings=None, fps: float = FPS):
        self.fn, self.settings, self.fps = fn, settings, fps

    def __call__(self, content, style_pos, content_info, style_info) -> np.ndarray:
        from umsd_live.model.motion.features import D_ROT, encode
        from umsd_live.model.motion.ground import ground_motion
        from umsd_live.model.motion.skeleton import Motion

        out = np.asarray(self.fn(content, style_pos, content_info, style_info), dtype=np.float32)
        c, o = motion_of(content, self.fps), motion_of(out, self.fps)
        rot, root, _ = ground_motion(c.rot, c.root_pos, o.rot, o.root_pos, self.fps, self.settings)
        v = encode(Motion(np.asarray(rot, np.float64), np.asarray(root, np.float64), self.fps)).vector()
        v[0, D_ROT:D_ROT + 3] = out[0, D_ROT:D_ROT + 3]  # frame 0's root velocity is padding in encode
        return v


def grounding_available() -> str | None:
    """None when model.motion.ground imports, else the reason it does not."""
    try:
        from umsd_live.model.motion.ground import ground_motion  # noqa: F401
    except ImportError as e:
        return str(e)
    return None


def _physical(motions: list[np.ndarray], fps: float, boundaries: list[int] | None,
              inputs: list[np.ndarray] | None = None, locomotion: list[bool] | None = None):
    """Skate, jerk and seams of the outputs; with inputs (the content clips, raw (T, 88)) also
    the grounding columns of each output against its input (metrics.pool_foot_stats)."""
    skate, jerk, seam, stats = [], [], [], []
    for k, x in enumerate(motions):
        pos = M.world_positions(x)  # (T, J, 3)
        if inputs is not None:
            stats.append(M.foot_stats(pos, M.world_positions(inputs[k]), fps))
        skate.append(M.foot_skate(pos, fps))
        jerk.append(M.mean_jerk(pos, fps))
        if boundaries is not None:
            b = [t for t in boundaries if 3 <= t < pos.shape[0]]
            r = M.seam_jerk_ratio(pos, b, fps) if b else float("nan")
            if np.isfinite(r):
                seam.append(r)
    out = {"foot_skate": float(np.mean(skate)), "jerk": float(np.mean(jerk))}
    out["seam_jerk"] = float(np.mean(seam)) if seam else None
    out.update(M.pool_foot_stats(stats, locomotion))
    return out


def fmd_spread(feats: np.ndarray, ref: np.ndarray, n_boot: int = 50, seed: int = 0) -> float:
    """Std of FMD over paired bootstrap resamples of the pairs: how much of a gap is noise."""
    rng = np.random.default_rng(seed)
    n = len(feats)
    vals = [M.frechet_distance(feats[i], ref[i]) for i in (rng.integers(0, n, n) for _ in range(n_boot))]
    return float(np.std(vals))


def sra_by_datasets(predicted: np.ndarray, target: np.ndarray, pairs: list[Pair], ds) -> dict[str, float]:
    """SRA per (content clip's dataset, style example's dataset), keyed "content <- style".

    Why: the style classifier learnt dataset-1's own styles (angry, proud, ...) from dataset-1's
    performer alone, so on a dataset-2 content asked for one of them it must credit a motion
    that keeps dataset-2's performer; the groups show how much of SRA that case holds."""
    keys = [f"{ds.clips[p.content].dataset} <- {ds.clips[p.style].dataset}" for p in pairs]
    return {k: 100.0 * float(np.mean([predicted[i] == target[i] for i, x in enumerate(keys) if x == k]))
            for k in sorted(set(keys))}


def judgeable(pairs: list[Pair], ds) -> np.ndarray:
    """(n,) bool: the training split has a clip of the pair's target style recorded in its
    content's dataset, so the style classifier has seen that performer in that style. The
    others ask a dataset-2 performer for a style only dataset-1 records, which the classifier
    seldom credits on dataset-2's performer even for a full motion analogy
    (benchmarks/style_analogy_probe.py): SRA there rewards becoming another performer."""
    seen = {(ds.clips[i].dataset, ds.clips[i].style) for i in ds.indices("train")}
    return np.array([(ds.clips[p.content].dataset, ds.clips[p.style].style) in seen for p in pairs], bool)


def score_outputs(name: str, outputs: list[np.ndarray], pairs: list[Pair], ds, models: EvalModels,
                  ref_feats: np.ndarray, fps: float = FPS, boundaries: list[int] | None = None,
                  inputs: list[np.ndarray] | None = None) -> dict:
    """One table row for outputs[k] produced from pairs[k] (inputs[k]: its content clip, raw)."""
    feats = models.features(outputs)
    pc = np.array(models.predict_content(outputs))
    ps = np.array(models.predict_style(outputs))
    target = np.array([ds.clips[p.style].style for p in pairs])
    ok = judgeable(pairs, ds)  # (n,) bool: pairs the style classifier can credit (judgeable's docstring)
    row = {"name": name, "n": len(outputs),
           "fmd": M.frechet_distance(feats, ref_feats), "fmd_std": fmd_spread(feats, ref_feats),
           "kmd": M.kernel_distance(feats, ref_feats), "diversity": M.diversity(feats),
           "cra": 100.0 * M.accuracy(pc, np.array([ds.clips[p.content].content for p in pairs])),
           "sra": 100.0 * M.accuracy(ps, target),
           "sra_by_style": {s: 100.0 * float((ps[target == s] == s).mean()) for s in sorted(set(target))},
           "sra_by_datasets": sra_by_datasets(ps, target, pairs, ds),
           "sra_judgeable": 100.0 * M.accuracy(ps[ok], target[ok]) if ok.any() else None, "n_judgeable": int(ok.sum()),
           "style_predicted": [str(x) for x in ps]}  # per pair, in the order of the JSON's "pairs"
    loco = [PR.is_locomotion(ds.clips[p.content].content) for p in pairs]
    row.update(_physical(outputs, fps, boundaries, inputs, loco))
    return row


def _run_transfer(name: str, fn: TransferFn, content: np.ndarray, style: np.ndarray, ci, si) -> np.ndarray:
    out = np.asarray(fn(content, style, ci, si), dtype=np.float32)
    if out.ndim != 2 or out.shape[1] != content.shape[1] or out.shape[0] < 1:
        raise ValueError(f"transfer '{name}' returned shape {out.shape}, expected (T, {content.shape[1]})")
    if not np.isfinite(out).all():
        raise ValueError(f"transfer '{name}' returned NaN/inf for content {ci.path}")
    return out


def _style_input(ds, i: int, max_frames: int) -> np.ndarray:
    return centre_crop(np.asarray(ds.clip_tensors(i)[1], dtype=np.float32), max_frames)


def evaluate_transfer(name: str, fn: TransferFn, pairs: list[Pair], ds, models: EvalModels,
                      max_frames: int = 240, boundaries: list[int] | None = None, progress: bool = True,
                      paired: PR.PairedSet | None = None) -> dict:
    """Run fn on every pair (and every paired case) and score it (one row)."""
    outputs, inputs, t0 = [], [], time.perf_counter()
    for p in tqdm(pairs, desc=name, disable=not progress, leave=False):
        content = centre_crop(ds.features[p.content].vector(), max_frames)
        outputs.append(_run_transfer(name, fn, content, _style_input(ds, p.style, max_frames),
                                     ds.clips[p.content], ds.clips[p.style]))
        inputs.append(content)
    sec = (time.perf_counter() - t0) / max(len(pairs), 1)
    refs = [centre_crop(ds.features[p.reference].vector(), max_frames) for p in pairs]
    row = score_outputs(name, outputs, pairs, ds, models, models.features(refs), boundaries=boundaries,
                        inputs=inputs)
    row["sec_per_pair"] = sec
    if paired is not None and paired.cases:
        outs = [M.world_positions(_run_transfer(name, fn, x, _style_input(ds, c.style, max_frames),
                                                ds.clips[c.content], ds.clips[c.style]))
                for c, x in tqdm(list(zip(paired.cases, paired.inputs)), desc=f"{name} (paired)",
                                 disable=not progress, leave=False)]
        row.update(paired.score(outs))
    return row


def evaluate_real(pairs: list[Pair], ds, models: EvalModels, max_frames: int = 240,
                  boundaries: list[int] | None = None, paired: PR.PairedSet | None = None) -> dict:
    """The "real" row: classifier accuracy on all validation clips, the FMD sampling floor."""
    refs = [centre_crop(ds.features[p.reference].vector(), max_frames) for p in pairs]
    floor = [centre_crop(ds.features[p.floor].vector(), max_frames) for p in pairs]
    ref_f, floor_f = models.features(refs), models.features(floor)
    val = sorted(ds.indices("val"))
    clips = [centre_crop(ds.features[i].vector(), max_frames) for i in val]
    pc, ps = models.predict_content(clips), models.predict_style(clips)
    row = {"name": "real val clips", "n": len(val),
           "fmd": M.frechet_distance(floor_f, ref_f), "fmd_std": fmd_spread(floor_f, ref_f),
           "kmd": M.kernel_distance(floor_f, ref_f),
           "diversity": M.diversity(floor_f),
           "cra": 100.0 * M.accuracy(np.array(pc), np.array([ds.clips[i].content for i in val])),
           "sra": 100.0 * M.accuracy(np.array(ps), np.array([ds.clips[i].style for i in val])),
           "sec_per_pair": None}
    row.update(_physical(clips, FPS, boundaries, clips, [PR.is_locomotion(ds.clips[i].content) for i in val]))
    if paired is not None and paired.cases:
        row.update(paired.score_real())
    return row


def format_table(rows: list[dict], columns: list[tuple[str, str, str]] | None = None) -> str:
    """One fixed-width table, a row per method; None shows as '-'."""
    cols = [c for c in (COLUMNS if columns is None else columns) if any(r.get(c[0]) is not None for r in rows)]
    w0 = max(len("method"), *(len(r["name"]) for r in rows))
    head = "method".ljust(w0) + "".join(f"  {h:>10}" for _, h, _ in cols)
    lines = [head, "-" * len(head)]
    for r in rows:
        cells = []
        for k, _, fmt in cols:
            v = r.get(k)
            cells.append(f"  {'-' if v is None else fmt.format(v):>10}")
        lines.append(r["name"].ljust(w0) + "".join(cells))
    return "\n".join(lines)


def paired_style_table(rows: list[dict]) -> str:
    """Paired error per target style and overall, then the paired cases' liveliness, a row per
    method ('' when no row has paired cases)."""
    styles = sorted({s for r in rows for s in (r.get("paired_by_style") or {})})
    if not styles:
        return ""
    cols = [(f"s:{s}", s, "{:.3f}") for s in styles] + [("paired", "all", "{:.3f}")] + PAIRED_LIVE_COLUMNS
    flat = [{**r, **{f"s:{s}": v for s, v in (r.get("paired_by_style") or {}).items()}} for r in rows]
    return format_table(flat, cols)


def classifier_summary(models: EvalModels) -> str:
    r = models.report
    lines = ["classifiers (trained on the train split; accuracy on held-out clips):"]
    for key, label in (("content_val", "content, val clips"), ("style_val", "style, val clips")):
        if key in r:
            s = r[key]
            lines.append(f"  {label:<34} acc {100 * s['acc']:5.1f}%  balanced {100 * s['balanced_acc']:5.1f}%"
                         f"  ({s['n']} clips, {s['classes']} classes, chance {100 / s['classes']:.1f}%)")
    for d, s in r.get("style_val_by_dataset", {}).items():
        lines.append(f"  {'style, val clips of ' + d:<34} acc {100 * s['acc']:5.1f}%  balanced "
                     f"{100 * s['balanced_acc']:5.1f}%  ({s['n']} clips, {s['classes']} classes)")
    x = r.get("style_cross_content")
    if x and x.get("n"):
        chance = np.mean([f["chance"] for f in x["folds"]])
        lines.append(f"  {'style, held-out contents':<34} acc {100 * x['acc']:5.1f}%  balanced "
                     f"{100 * x['balanced_acc']:5.1f}%  ({x['n']} clips, {len(x['folds'])} folds, "
                     f"chance {100 * chance:.1f}%)")
    return "\n".join(lines)


def evaluate(ds, models: EvalModels, transfers: list[tuple[str, TransferFn]], n_pairs: int = 64,
             seed: int = 0, max_frames: int = 240, boundaries: list[int] | None = None,
             progress: bool = True, n_paired: int = 24) -> dict:
    """Score the given transfers plus both baselines and the real clips on the same pairs
    (and n_paired paired cases, model/eval/paired.py; 0 = none)."""
    pairs = make_pairs(ds, n_pairs, seed)
    cases = PR.make_paired_cases(ds, n_paired, seed)
    ps = PR.PairedSet(cases, ds, FPS) if cases else None
    rows = [evaluate_transfer(name, fn, pairs, ds, models, max_frames, boundaries, progress, ps)
            for name, fn in transfers]
    rows.append(evaluate_transfer("identity (content)", identity_transfer, pairs, ds, models, max_frames,
                                  boundaries, progress, ps))
    rows.append(evaluate_transfer("copy style clip", copy_style_transfer(ds, max_frames), pairs, ds, models,
                                  max_frames, boundaries, progress, ps))
    for r in rows[-2:]:
        r["sec_per_pair"] = None  # baselines cost nothing worth a column
    rows.append(evaluate_real(pairs, ds, models, max_frames, boundaries, ps))
    return {"rows": rows, "classifiers": models.report, "classifier_cache": models.path,
            "pairs": [p.describe(ds) for p in pairs], "n_pairs": n_pairs, "seed": seed,
            "paired_cases": [c.describe(ds) for c in cases], "n_paired": len(cases),
            "max_frames": max_frames, "fps": FPS,
            "units": {"fmd": "squared feature distance", "fmd_std": "bootstrap std of fmd over the pairs",
                      "kmd": "unbiased MMD^2, cubic kernel", "diversity": "feature distance", "cra": "%", "sra": "%", "foot_skate": "cm/s",
                      "jerk": "m/s^3", "seam_jerk": "jerk at window boundaries / elsewhere",
                      "planted_ratio": "output's planted toe-frame fraction / input's (floor: the input's toe level)",
                      "slide": "cm/s, toe speed over the input's planted toe-frames",
                      "slide_in": "cm/s, the same for the input",
                      "toe_min": "cm, lowest toe of an output minus the input's toe level (min over outputs)",
                      "toe_median": "cm, the same, median over outputs", "jerk_ratio": "mean jerk output / input",
                      "live_toe": "toe height std output / input, locomotion pairs",
                      "live_hand": "hand swing spread output / input, locomotion pairs",
                      "tilt_p99": "degrees, Hips->Neck from vertical, 99th pct of the clips' 99th pcts",
                      "paired": "mean joint error vs the aligned real take / the input's (1 = copying the input)",
                      "paired_err": "body heights"}}


def report(result: dict, models: EvalModels, json_path: str | None) -> None:
    """Print the table and the classifiers' own accuracy; write the JSON when asked."""
    print(format_table(result["rows"]))
    print("grounding, each output against its content clip (ratios output / input; live: locomotion pairs):")
    print(format_table(result["rows"], GROUND_COLUMNS))
    by_style = paired_style_table(result["rows"])
    if by_style:
        print(f"paired error by target style ({result.get('n_paired', 0)} dataset-2 cases; 1 = copying the input; "
              "live: locomotion cases):")
        print(by_style)
    print(classifier_summary(models))
    if json_path:
        write_json(result, json_path)
        print(f"wrote {json_path}")


def write_json(result: dict, path: str) -> None:
    with open(path, "w") as f:
        json.dump(result, f, indent=1, default=lambda o: asdict(o) if hasattr(o, "__dataclass_fields__") else str(o))


def emit_json(result: dict, path: str | None) -> None:
    """A benchmark's result: written to `path` when one is given, and printed."""
    if path:
        write_json(result, path)
    print(json.dumps(result, indent=1))


def as_validation(ds):
    """Every clip of ds as a validation clip (a held-out evaluation folder)."""
    from dataclasses import replace

    if not ds.clips:
        raise ValueError(f"{ds.root}: no labelled clips (file names dataset-N_{{content}}_{{style}}_{{take}}.bvh)")
    ds.clips = [replace(c, split="val") for c in ds.clips]
    return ds


def score_files(models: EvalModels, paths: list[str], json_out: str | None = None) -> int:
    """`umsd eval --score`: what the classifiers see in any BVH, plus foot skate and jerk."""
    import sys

    from umsd_live.model.motion.features import encode

    from umsd_live.model.motion.reader import MotionReadError, read_canonical, to_model_rate

    rows = []
    for p in paths:
        try:
            x = encode(to_model_rate(read_canonical(p))).vector()
        except MotionReadError as e:
            print(f"umsd eval: {e}", file=sys.stderr)
            return 2
        top = models.top([x])[0]
        pos = M.world_positions(x)
        rows.append({"file": p, "frames": int(x.shape[0]), "content": top["content"], "style": top["style"],
                     "foot_skate": M.foot_skate(pos, FPS), "jerk": M.mean_jerk(pos, FPS)})
        fmt = lambda lst: ", ".join(f"{n} {100 * q:.0f}%" for n, q in lst)  # noqa: E731
        print(f"{p}: {x.shape[0]} frames | content: {fmt(top['content'])} | style: {fmt(top['style'])} | "
              f"skate {rows[-1]['foot_skate']:.2f} cm/s, jerk {rows[-1]['jerk']:.1f} m/s^3")
    if json_out:
        write_json({"scores": rows, "classifiers": models.report}, json_out)
    return 0


# --------------------------------------------------------------------------------------- CLI

@dataclass(frozen=True)
class EvalSettings:
    """`umsd eval`'s flags, one per field (model/settings.py)."""

    checkpoint: str | None = setting(None, help="model checkpoint (default: model/checkpoints/default.pt or "
                                                "$UMSD_CHECKPOINT)")
    json: str | None = setting(None, help="write the full result (rows, pairs, classifier report) here")
    steps: int = setting(DEFAULT_STEPS, flag="--sampling-steps", renamed=("--steps",), metavar="K",
                         help=f"DDIM sampling steps (default {DEFAULT_STEPS})")
    pairs: int = setting(64, help="validation transfer pairs (default 64)")
    seed: int = setting(0, help="pair selection and sampler noise seed")
    guidance: float | None = setting(None, help="style guidance weight w (model/net/sample.py; default: umsd "
                                                "transfer's default)")
    mode: str = setting("offline", choices=("offline", "stream"),
                        help="offline: one bidirectional span per clip; stream: the block-causal computation "
                             "of the streaming runtime (windows of --hop frames, --lookahead frames ahead)")
    hop: int = setting(16, help="stream mode: window hop H (frames)")
    lookahead: int = setting(4, help="stream mode: lookahead L (frames)")
    root: str = setting("both", choices=(*ROOT_MODES, "both"),
                        help="model rows: content trajectory (what `umsd transfer` writes), the model's own root "
                             "track (the network's output, as the paper scores it), or both rows (default; the "
                             "samples are shared, so the second row is free)")
    max_frames: int = setting(240, help="centre-crop every clip to this many frames")
    data: str | None = setting(None, help="dataset root (default: $UMSD_DATA or ../shared/data); its train split "
                                          "trains the classifiers, its val split gives the pairs")
    eval_data: str | None = setting(None, help="draw the pairs (and the real reference clips) from every labelled "
                                               "clip under this folder instead (dataset-N_{content}_{style}_{take}.bvh)")
    score: list[str] | None = setting(None, nargs="+", metavar="BVH", help="only classify these BVH files (top "
                                      "contents and styles) and measure foot skate and jerk")
    no_model: bool = setting(False, action="store_true", help="baselines and real clips only (no checkpoint needed)")
    no_ground: bool = setting(False, action="store_true",
                              help="score the model's raw output (default: the content-root row is grounded against "
                                   "the content clip by model.motion.ground, as the runtime does)")
    paired: int = setting(24, help="paired-error cases: dataset-2 normal takes restyled into the dataset-2 styles "
                                   "(default 24; 0 = none)")
    retrain_classifiers: bool = setting(False, action="store_true", help="ignore the classifier cache")
    threads: int = setting(1, help="torch CPU threads (default 1: batch-1 sampling of this model gains nothing from "
                                   "more, and loses much when the cores are shared; 0 = torch default)")
    no_progress: bool = setting(False, action="store_true")


SETTINGS = EvalSettings


def add_arguments(p) -> None:
    add_flags(p, EvalSettings, toml=False)


def run(args) -> int:
    import sys

    import torch

    from umsd_live.model.motion.dataset import load_dataset

    from .classifiers import load_or_train
    from .transfer import ModelTransfer, TransferError, load_model

    if args.threads > 0:
        torch.set_num_threads(args.threads)
    progress = not args.no_progress
    if args.guidance is None:
        from .transfer import DEFAULT_GUIDANCE
        args.guidance = DEFAULT_GUIDANCE
    if args.pairs < 2:
        print("umsd eval: --pairs must be >= 2 (FMD needs a covariance)", file=sys.stderr)
        return 2
    transfers, boundaries, ckpt = [], None, None
    if not args.no_model and not args.score:
        try:
            model, cfg, stats = load_model(args.checkpoint)
        except TransferError as e:
            print(f"umsd eval: {e} (--no-model scores the baselines alone)", file=sys.stderr)
            return 2
        from umsd_live.model.net.checkpoint import default_checkpoint_path

        ckpt = str(args.checkpoint or default_checkpoint_path())
        hop = args.hop if args.mode == "stream" else None
        la = args.lookahead if args.mode == "stream" else 0
        if args.mode == "stream":
            boundaries = list(range(args.hop, args.max_frames + 10 * args.hop, args.hop))
            label = f"UMSD stream H={args.hop} L={la}, {args.steps} steps"
        else:
            label = f"UMSD offline, {args.steps} DDIM steps"
        roots = ("content", "model") if args.root == "both" else (args.root,)
        if args.guidance:
            label += f", guidance {args.guidance:g}"
        fn = ModelTransfer(model, stats, args.steps, args.seed, roots[0], hop, la, guidance=args.guidance)
        if not args.no_ground:
            why = grounding_available()
            if why is not None:
                print(f"umsd eval: grounding needs umsd_live.model.motion.ground ({why}); --no-ground scores "
                      "the raw output", file=sys.stderr)
                return 2
        for r in roots:
            f = fn if r == roots[0] else fn.with_root(r)
            # only the content root is grounded: the stage keeps the performer's root path and
            # plants, so against the model's own path it would drag the legs (measured: planted
            # ratio 0.26 on locomotion, paired error 3.1); that row stays the network's output
            ground = not args.no_ground and r == "content"
            transfers.append((f"{label}, {r} root" + (", grounded" if ground else ""),
                              GroundedTransfer(f) if ground else f))
    try:
        ds = load_dataset(args.data, progress=progress)
    except (FileNotFoundError, ValueError) as e:
        print(f"umsd eval: {e}", file=sys.stderr)
        return 2
    models = load_or_train(ds, force=args.retrain_classifiers, progress=progress)
    if args.score:
        return score_files(models, args.score, args.json)
    if args.eval_data:
        try:
            ds = as_validation(load_dataset(args.eval_data, progress=progress))
        except (FileNotFoundError, ValueError) as e:
            print(f"umsd eval: {e}", file=sys.stderr)
            return 2
    result = evaluate(ds, models, transfers, args.pairs, args.seed, args.max_frames, boundaries, progress,
                      max(args.paired, 0))
    if len(transfers) == 2:  # the second root mode reused the first row's samples: same cost
        result["rows"][1]["sec_per_pair"] = result["rows"][0]["sec_per_pair"]
    if ckpt is not None:
        import hashlib
        from pathlib import Path

        result["checkpoint_sha1"] = hashlib.sha1(Path(ckpt).read_bytes()).hexdigest()
    result.update({"grounded": bool(transfers) and not args.no_ground and args.root != "model",
                   "checkpoint": ckpt, "mode": args.mode,
                   "steps": args.steps, "guidance": args.guidance, "root": args.root,
                   "hop": args.hop if args.mode == "stream" else None,
                   "lookahead": args.lookahead if args.mode == "stream" else None})
    report(result, models, args.json)
    return 0


__all__ = ["TransferFn", "Pair", "make_pairs", "centre_crop", "identity_transfer", "copy_style_transfer",
           "GROUND_COLUMNS", "PAIRED_LIVE_COLUMNS", "motion_of", "GroundedTransfer", "grounding_available",
           "paired_style_table",
           "score_outputs", "evaluate_transfer", "evaluate_real", "format_table", "classifier_summary",
           "evaluate", "report", "write_json", "FPS", "as_validation", "score_files", "add_arguments", "run"]
