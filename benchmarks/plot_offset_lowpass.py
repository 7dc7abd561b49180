"""The runtime's style-offset low-pass, old (one stage, 0.1 s) against the default (two stages of
StreamSettings.smooth_s, 0.055 s): analytic gain and the gain measured through Stylizer._smooth on 4-degree sinusoids.

    .venv/bin/python benchmarks/plot_offset_lowpass.py   # -> docs/eval/offset_lowpass.png
"""
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from umsd_live.model.motion.skeleton import NUM_JOINTS  # noqa: E402
from umsd_live.runtime.stream import StreamSettings, StreamState, Stylizer  # noqa: E402

FPS = 30.0


def gain(tau, stages, f):
    a = 1.0 - np.exp(-1.0 / (FPS * tau))
    return np.abs(a / (1.0 - (1.0 - a) * np.exp(-2j * np.pi * f / FPS))) ** stages


def measured(sty, tau, stages, f, n=600, amp=np.radians(4.0)):
    sty.settings = StreamSettings(smooth_s=tau, smooth_stages=stages)
    t = np.arange(n) / FPS
    ang = amp * np.sin(2 * np.pi * f * t)
    q = np.zeros((n, NUM_JOINTS, 4))
    q[..., 0], q[..., 1] = np.cos(ang / 2)[:, None], np.sin(ang / 2)[:, None]
    st = StreamState(engine=None)
    outs = []
    for i in range(n):
        o, _, st = sty._smooth(st, q[i:i + 1], np.zeros(1))
        outs.append(o)
    out = np.concatenate(outs)
    got = 2 * np.arctan2(out[120:, 0, 1], out[120:, 0, 0])
    basis = np.stack([np.sin(2 * np.pi * f * t[120:]), np.cos(2 * np.pi * f * t[120:])], 1)
    return float(np.hypot(*np.linalg.lstsq(basis, got, rcond=None)[0])) / amp


def main():
    sty = Stylizer.from_checkpoint()
    f = np.linspace(0.1, 15.0, 300)
    fm = np.array([0.5, 1, 2, 3, 5, 7, 10, 13])
    fig, ax = plt.subplots(figsize=(7, 4))
    for (tau, n, lab, c) in ((0.1, 1, "before: 1 stage, 0.1 s (delay 84 ms)", "tab:gray"),
                             (0.05, 2, "2 stages, 0.05 s (delay 70 ms; the default until stage 6)", "tab:cyan"),
                             (StreamSettings().smooth_s, 2, f"default: 2 stages, {StreamSettings().smooth_s} s (delay 80 ms)",
                              "tab:blue")):
        ax.plot(f, gain(tau, n, f), color=c, label=lab)
        ax.plot(fm, [measured(sty, tau, n, x) for x in fm], "o", color=c, ms=4)
    ax.axvspan(1, 3, color="tab:green", alpha=0.1, label="gait / style motion (1-3 Hz)")
    ax.set_xlabel("frequency of the style offset, Hz (30 fps grid)")
    ax.set_ylabel("gain")
    ax.set_title("style-offset low-pass: analytic (lines), measured through Stylizer._smooth (dots)")
    ax.title.set_fontsize(9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    out = REPO / "docs" / "eval" / "offset_lowpass.png"
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
