"""One-off measurement (session 8): the cost of the same student graph ticked at 60 fps (as a
60 fps student of the same size would be) against the committed 30 fps grid, alternating, same process. Features are wrong at 60 fps (the
student was trained at 30): this measures cost and latency only.

    .venv/bin/python docs/bench/experiments/model_rate_60fps.py docs/bench/experiments/model_rate_60fps.json
"""
import json, sys
import torch
torch.set_num_threads(1)
import umsd_live.runtime.stream as rs, umsd_live.runtime.stream_io as rio, umsd_live.runtime.bench as rb
from umsd_live.runtime.stream import StreamSettings, Stylizer

def build(fps):
    for m in (rs, rio, rb):
        m.MODEL_FPS = fps
    s = Stylizer.from_checkpoint(None, settings=StreamSettings(compile=True))
    s.warmup(1)
    return s

frames = rb.demo_frames(11.0)
res = {30: [], 60: []}
stys = {30: build(30.0)}
stys[60] = build(60.0)
for _ in range(3):
    for fps in (30, 60):
        for m in (rs, rio, rb):
            m.MODEL_FPS = float(fps)
        r = rb.measure(stys[fps], frames, 1)
        res[fps].append({k: float(r[k]) for k in ("amortized_ms_per_output_frame", "amortized_ms_per_output_frame_median",
                                            "window_ms_median", "window_ms_p99", "frame_latency_ms_p99",
                                            "nominal_latency_ms_p99")})
        print(fps, res[fps][-1], flush=True)
text = json.dumps({"graphs": stys[60].graphs(), "runs": res}, indent=1)
if len(sys.argv) > 1:
    with open(sys.argv[1], "w") as f:
        f.write(text + "\n")
print(text)
