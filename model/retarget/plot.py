"""Side-by-side PNG of the same frame on two (or more) rigs (matplotlib, Agg backend).

Each panel is drawn in its own units around its own Hips' ground point, from the same
viewpoint: the right-handed Y-up world is shown Z-up as (x, -z, y), a proper rotation, so
left stays left. Left limbs are blue, right limbs red, the torso black; joints the role map
places are filled dots, joints it does not (folded or kept at rest) hollow; joints above the
Hips (a ground-projection root) are left out. The camera looks at the character's front-left.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .align import Rig


@dataclass
class Panel:
    title: str
    positions: np.ndarray  # (J, 3) world, right-handed Y up
    parents: list[int]
    sides: list[str]  # per joint "L", "R" or "C"
    mapped: list[bool]
    hips: int = 0
    above_hips: tuple[int, ...] = ()  # joints above the Hips (a ground-projection root): not drawn
    across: tuple[int, int] | None = None  # (left hip, right hip) joints: gives the facing


def rig_panel(title: str, rig: Rig, positions: np.ndarray) -> Panel:
    """A panel for one frame (J, 3) of a rig; sides and mapped flags come from its roles."""
    role_of = rig.role_of()
    sides, mapped = [], []
    for j in range(rig.num_joints):
        k = j
        while k >= 0 and k not in role_of:
            k = rig.parents[k]
        r = role_of.get(k, "")
        sides.append(r[-1] if r.endswith(("_L", "_R")) else "C")
        mapped.append(j in role_of)
    h = rig.roles["Hips"]
    above, k = [], rig.parents[h]
    while k >= 0:
        above.append(k)
        k = rig.parents[k]
    across = (rig.roles["UpperLeg_L"], rig.roles["UpperLeg_R"]) if "UpperLeg_L" in rig.roles else None
    return Panel(title, np.asarray(positions, np.float64), list(rig.parents), sides, mapped, h,
                 tuple(above), across)


def _view_azim(pn: Panel) -> float:
    """Camera azimuth (degrees) 35 degrees off the character's front, in the plotted frame."""
    if pn.across is None:
        return -62.0
    left = pn.positions[pn.across[0]] - pn.positions[pn.across[1]]
    fwd = np.cross(left, [0.0, 1.0, 0.0])  # left x up = forward (right-handed, Y up)
    return float(np.degrees(np.arctan2(-fwd[2], fwd[0]))) + 35.0


def side_by_side_png(path: str, panels: list[Panel], suptitle: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"L": "#1f5fbf", "R": "#c8281e", "C": "#222222"}
    fig = plt.figure(figsize=(5.2 * len(panels), 6.0), dpi=110)
    for i, pn in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), i + 1, projection="3d")
        p = pn.positions.copy()
        hips = p[pn.hips].copy()
        p[:, 0] -= hips[0]
        p[:, 2] -= hips[2]
        q = np.stack((p[:, 0], -p[:, 2], p[:, 1]), -1)  # Y-up right-handed -> Z-up right-handed
        body = [j for j in range(len(q)) if j not in pn.above_hips]
        half = 0.55 * max(float(np.ptp(q[body], 0).max()), 1e-9)
        g = np.array([[-half, -half], [half, -half], [half, half], [-half, half], [-half, -half]])
        ax.plot(g[:, 0], g[:, 1], np.zeros(5), color="#999999", lw=0.8)
        for j, par in enumerate(pn.parents):
            if par >= 0 and j not in pn.above_hips and par not in pn.above_hips:
                ax.plot(*q[[par, j]].T, color=colors[pn.sides[j]], lw=2.4)
        m = np.array(pn.mapped)
        shown = np.ones(len(q), bool)
        shown[list(pn.above_hips)] = False
        cols = np.array([colors[s] for s in pn.sides])
        ax.scatter(*q[m & shown].T, s=14, c=list(cols[m & shown]), depthshade=False)
        if (~m & shown).any():
            ax.scatter(*q[~m & shown].T, s=22, facecolors="none", edgecolors=list(cols[~m & shown]),
                       depthshade=False)
        ax.set_xlim(-half, half)
        ax.set_ylim(-half, half)
        ax.set_zlim(0, 2 * half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=12, azim=_view_azim(pn))
        ax.set_title(pn.title, fontsize=10)
        ax.set_xlabel("x (left)", fontsize=8)
        ax.set_ylabel("-z", fontsize=8)
        ax.set_zlabel("y (up)", fontsize=8)
        ax.tick_params(labelsize=7)
    if suptitle:
        fig.suptitle(suptitle, fontsize=11)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
