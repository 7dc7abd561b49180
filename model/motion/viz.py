"""Side-by-side pictures of a transfer: content | style example | result.

Rows (each column is one clip):
  1. side view filmstrip: the skeleton at FILM_FRAMES evenly spaced frames, root-relative and
     heading-free (the body faces right), spaced along the page: posture (a bent back, bent
     knees) shows here;
  2. front view filmstrip of the same frames: arm carriage and stance width show here;
  3. joint heights over time (head, hands, feet): rhythm and amplitude show here;
  4. ground path seen from above: the result must follow the content's path.
"""
from __future__ import annotations

import numpy as np
import torch

from umsd_live.model.motion.features import encode, local_positions
from umsd_live.model.motion.skeleton import JOINTS, PARENTS, Motion

FILM_FRAMES = 6
TRACE_JOINTS = ("Head", "Hand_L", "Hand_R", "Toes_L", "Toes_R")
_LEFT = {j for j, n in enumerate(JOINTS) if n.endswith("_L")}


def body_positions(m: Motion) -> np.ndarray:
    """(T, J, 3) root-relative, heading-free joint positions (Hips at (0, h, 0), facing +Z)."""
    f = encode(m)
    return local_positions(torch.from_numpy(f.rot), torch.from_numpy(f.root[:, 3])).numpy()


def _film(ax, pos: np.ndarray, frames: np.ndarray, horiz: int, spacing: float, fps: float) -> None:
    """Draw skeletons pos[frames] (J, 3) with axis `horiz` horizontal, Y up, spaced apart."""
    for k, t in enumerate(frames):
        p = pos[t]
        dx = k * spacing
        for j, par in enumerate(PARENTS):
            if par < 0:
                continue
            c = "tab:blue" if j in _LEFT else ("tab:red" if JOINTS[j].endswith("_R") else "0.2")
            ax.plot([p[par, horiz] + dx, p[j, horiz] + dx], [p[par, 1], p[j, 1]], color=c, lw=1.6)
        ax.text(dx, -12, f"{t / fps:.1f}s", ha="center", fontsize=7, color="0.4")
    ax.axhline(0, color="0.7", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def plot_transfer(content: Motion, style: Motion, result: Motion, path: str, title: str = "",
                  frames: int = FILM_FRAMES) -> None:
    """Write the content / style / result figure to `path` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    clips = [("content", content), ("style example", style), ("result", result)]
    body = [body_positions(m) for _, m in clips]
    world = [m.positions() for _, m in clips]
    fig, ax = plt.subplots(4, 3, figsize=(15, 10.5), gridspec_kw={"height_ratios": [1.2, 1.2, 0.9, 0.9]},
                           layout="constrained")
    top = max(b[..., 1].max() for b in body) + 10
    spacing = 70.0
    for col, ((name, m), b, w) in enumerate(zip(clips, body, world)):
        T = b.shape[0]
        idx = np.unique(np.linspace(0, T - 1, frames).round().astype(int))
        for row, horiz, view in ((0, 2, "side"), (1, 0, "front")):
            a = ax[row, col]
            _film(a, b, idx, horiz, spacing, m.fps)
            a.set_ylim(-20, top)
            a.set_xlim(-spacing / 2, spacing * (frames - 0.5))
            a.set_title(f"{name}: {view} view  ({T} frames, {T / m.fps:.1f} s)", fontsize=9)
        a = ax[2, col]
        t = np.arange(T) / m.fps
        for n in TRACE_JOINTS:
            a.plot(t, w[:, JOINTS.index(n), 1], lw=1, label=n)
        a.set_ylim(0, top)
        a.set_xlabel("s", fontsize=8)
        a.set_ylabel("height (cm)", fontsize=8)
        a.tick_params(labelsize=7)
        if col == 0:
            a.legend(fontsize=7, ncol=len(TRACE_JOINTS), loc="upper right")
        a = ax[3, col]
        a.plot(w[:, 0, 0], w[:, 0, 2], color="0.2", lw=1.2, label=name)
        if name == "result":
            a.plot(world[0][:, 0, 0], world[0][:, 0, 2], color="tab:orange", lw=1, ls="--", label="content path")
            a.legend(fontsize=7)
        a.plot(w[0, 0, 0], w[0, 0, 2], "o", color="tab:green", ms=4)
        a.set_aspect("equal", adjustable="datalim")
        a.set_xlabel("x (cm)", fontsize=8)
        a.set_ylabel("z (cm)", fontsize=8)
        a.tick_params(labelsize=7)
        a.set_title("Hips path from above (dot = start)", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.savefig(path, dpi=80)
    plt.close(fig)


__all__ = ["FILM_FRAMES", "TRACE_JOINTS", "body_positions", "plot_transfer"]
