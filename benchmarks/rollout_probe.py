"""Fixed probe of the rollout fine-tuning: the K = 2, hop 1, lookahead 1 chain (model.net.rollout.sample_chain)
on 31 windows of the distillation pool (the last 124, every 4th), per student training checkpoint: feature and joint-position error
against the teacher, mean joint acceleration (m/s^2) and its error (model/checkpoints/README.md quotes it).

    .venv/bin/python benchmarks/rollout_probe.py runs/student2/last.pt runs/student3/last.pt

It reads the distillation pool runs/student2/pool.pt (made by stage 1 of the student, same README)."""
import sys, torch, numpy as np
torch.set_num_threads(1)
from umsd_live.model.net.checkpoint import load_checkpoint
from umsd_live.model.net.diffusion import default_timesteps
from umsd_live.model.net.distill import make_student
from umsd_live.model.net.losses import joint_acceleration as _acc
from umsd_live.model.net.rollout import sample_chain
from umsd_live.model.net.losses import motion_positions
teacher, cfg, norm = load_checkpoint(None)
pool = torch.load("runs/student2/pool.pt", weights_only=True)
idx = torch.arange(900, 1024, 4)
b = {k: v[idx] for k, v in pool.items()}
ts = default_timesteps(2, cfg.diffusion_steps)  # what the student was distilled for at K = 2
pt, _ = motion_positions(norm.denorm_motion(b["x0"]))
pc, _ = motion_positions(norm.denorm_motion(b["content"]))
print("teacher |acc|", _acc(pt).abs().mean().item(), "content |acc|", _acc(pc).abs().mean().item())
for path in sys.argv[1:]:
    st = make_student(teacher).eval()
    st.load_state_dict({k: v.float() for k, v in torch.load(path, weights_only=True)["model"].items()})
    with torch.no_grad():
        x0 = sample_chain(st, b["z"], b["content"], st.encode_style(b["style"], b["style_mask"]), ts, 1, 1)
        p, _ = motion_positions(norm.denorm_motion(x0))
    print(path, "feat err", round((x0 - b["x0"]).abs().mean().item(), 4), "pos err dm", round((p - pt).abs().mean().item() / 10, 4),
          "|acc|", round(_acc(p).abs().mean().item(), 3), "acc err", round((_acc(p) - _acc(pt)).abs().mean().item(), 3))
