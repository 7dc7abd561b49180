"""Experiment (not the product): reconstruction-delta transfer, out = f(c,s) * f(c,c)^-1 * c per joint.

Run from the repository root: .venv/bin/python docs/eval/experiments/delta_transfer.py 64
(writes delta_transfer_64.json beside this file). f(c,s) is the
default teacher's DDIM-50 sample with guidance g, f(c,c) its sample with the content's own
positions as the style example (guidance 0), same noise; alpha scales the offset by slerp."""
import sys, json, time
from pathlib import Path
import numpy as np, torch
sys.path.insert(0, ".")
from umsd_live.model.eval.transfer import load_model, sample_features, apply_root
from umsd_live.model.eval import evaluate as E
from umsd_live.model.eval.classifiers import load_or_train
from umsd_live.model.motion.dataset import load_dataset
from umsd_live.model.motion.features import D_ROT, from_vector, local_positions
from umsd_live.model.motion.quat import quat_mul, quat_conj, quat_slerp, quat_identity
torch.set_num_threads(2)
model, cfg, stats = load_model(None)
ds = load_dataset(None, progress=False)
models = load_or_train(ds, progress=False)
N = int(sys.argv[1]) if len(sys.argv) > 1 else 64
pairs = E.make_pairs(ds, N, 0)
cache = {}
def raws(content, style_pos, ci, si):
    k = (ci.path, si.path)
    if k not in cache:
        rot, root = from_vector(torch.from_numpy(content))
        own = local_positions(rot, root[..., 3]).reshape(len(content), -1).numpy()
        d = {}
        for g in (0.5, 1.0):
            d[g] = sample_features(model, stats, content, style_pos, 50, 0, guidance=g)
        d["r"] = sample_features(model, stats, content, own, 50, 0, guidance=0.0)
        cache[k] = d
    return cache[k]
def compose(content, s, r, alpha):
    T = len(content)
    qc = torch.from_numpy(content[:, :D_ROT]).reshape(T, -1, 4).double()
    qs = torch.from_numpy(s[:, :D_ROT]).reshape(T, -1, 4).double()
    qr = torch.from_numpy(r[:, :D_ROT]).reshape(T, -1, 4).double()
    off = quat_mul(qs, quat_conj(qr))
    if alpha != 1.0:
        off = quat_slerp(quat_identity(off.shape[:-1], torch.float64), off, torch.full(off.shape[:-1] + (1,), alpha, dtype=torch.float64))
    q = quat_mul(off, qc)
    q = q / q.norm(dim=-1, keepdim=True)
    out = content.copy()
    out[:, :D_ROT] = q.reshape(T, -1).numpy()
    out[:, D_ROT + 3] = content[:, D_ROT + 3] + alpha * (s[:, D_ROT + 3] - r[:, D_ROT + 3])
    return out
def fn_for(g, alpha):
    def fn(content, style_pos, ci, si):
        d = raws(content, style_pos, ci, si)
        return compose(content, d[g], d["r"], alpha)
    return fn
def fn_plain(g):
    def fn(content, style_pos, ci, si):
        return apply_root(raws(content, style_pos, ci, si)[g], content, "content")
    return fn
def fn_recon(content, style_pos, ci, si):
    return apply_root(raws(content, style_pos, ci, si)["r"], content, "content")
rows = []
specs = [("plain g0.5", fn_plain(0.5)), ("recon", fn_recon)] + [(f"delta g{g} a{a}", fn_for(g, a)) for g in (0.5, 1.0) for a in (1.0, 1.5, 2.0)]
for name, fn in specs:
    t0 = time.time()
    r = E.evaluate_transfer(name, fn, pairs, ds, models, 240, None, progress=False)
    rows.append(r)
    print(f"{name:18s} FMD {r['fmd']:.2f} CRA {r['cra']:.1f} SRA {r['sra']:.1f} jerk {r['jerk']:.1f} skate {r['foot_skate']:.2f}  ({time.time()-t0:.0f}s)", flush=True)
json.dump(rows, open(Path(__file__).with_name(f"delta_transfer_{N}.json"), "w"), indent=1, default=float)
