"""The built-in procedural neutral walk: a TEST SIGNAL, not captured motion.

It lets `umsd live` run on a fresh machine with no data and no mocap. The walk is built
from one standing reference pose (a Bandai dataset-1 frame, heading removed; its local
rotations carry the rig's bone twists so the signal stays close to what the model saw in
training) and world-space swings in the body's sagittal plane (hips, knees, ankles,
shoulders, elbows), a small pelvis/chest counter-rotation and hip bob, walking at about
1 m/s around a circle of 2.5 m radius.

Construction per frame: the standing pose's world rotations S_j (forward kinematics of the
reference), a world delta A_j per segment, G_j = Y(heading) A_j S_j, then local rotations
L_j = G_parent^-1 G_j (Hips keeps its world rotation, as the canonical skeleton does).
"""
from __future__ import annotations

import math

import numpy as np
import torch

from umsd_live.model.motion.fk import forward_kinematics
from umsd_live.model.motion.quat import quat_conj, quat_from_axis_angle, quat_mul, quat_normalize
from umsd_live.model.motion.skeleton import JOINTS, NUM_JOINTS, OFFSETS, PARENTS

from .replay import ClockedSource

# standing reference: dataset-1_bow_normal_001.bvh frame 0, facing +Z (local w, x, y, z)
_STAND = np.array([
    [0.7059, -0.0012, 0.0012, 0.7083], [0.6938, 0.7193, 0.0360, -0.0052],
    [0.9995, 0.0181, -0.0080, -0.0242], [0.9992, 0.0393, -0.0040, -0.0014],
    [0.9985, 0.0419, 0.0006, 0.0346], [0.4833, -0.4548, -0.5168, -0.5409],
    [0.7874, -0.1918, 0.2198, -0.5430], [0.9866, 0.0000, -0.1631, 0.0000],
    [0.9175, 0.3863, 0.0319, 0.0891], [0.5573, 0.5204, -0.4368, 0.4773],
    [0.8209, -0.0653, 0.1605, -0.5441], [0.9756, 0.0000, -0.2193, 0.0000],
    [0.9491, 0.3008, 0.0523, 0.0780], [0.0045, 0.0119, -0.0337, 0.9994],
    [0.9998, 0.0000, 0.0219, 0.0000], [0.8957, -0.0936, -0.4321, 0.0467],
    [0.9896, 0.0000, -0.1442, 0.0000], [0.1302, -0.9907, -0.0345, -0.0215],
    [0.9992, 0.0000, 0.0408, 0.0000], [0.8283, -0.2778, -0.4622, 0.1518],
    [0.9896, 0.0000, -0.1442, 0.0000],
], dtype=np.float64)
STAND_HEIGHT = 93.99  # cm, Hips above the ground in the reference frame

_J = {n: i for i, n in enumerate(JOINTS)}
_X = torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)  # body left axis (sagittal swings)
_Y = torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64)


class DemoWalk:
    """Procedural walk: pose(time) -> (rot (J, 4) float32, root_pos (3,) float32 cm)."""

    def __init__(self, speed_cm_s: float = 100.0, cadence_hz: float = 0.9, radius_cm: float = 250.0):
        self.speed = speed_cm_s
        self.cadence = cadence_hz  # gait cycles (two steps) per second
        self.radius = radius_cm
        stand = quat_normalize(torch.from_numpy(_STAND))
        _, self._S = forward_kinematics(stand, torch.from_numpy(OFFSETS), PARENTS)  # (J, 4) world
        self._parents = torch.tensor([max(p, 0) for p in PARENTS])

    def _deltas(self, phi: float) -> torch.Tensor:
        """World delta rotation per joint for gait phase phi (radians) -> (J, 4)."""
        d = math.radians
        ang = {}  # joint -> (axis, angle): the segment from this joint down takes this swing
        s = math.sin(phi)
        pelvis, chest = d(4.0) * s, -d(3.0) * s
        for side, sgn in (("L", 1.0), ("R", -1.0)):
            ph = phi if side == "L" else phi + math.pi
            hip = d(20.0) * math.sin(ph)  # flexion, forward positive
            knee = d(5.0) + d(50.0) * max(0.0, math.cos(ph + 0.4)) ** 2
            shin = hip - knee
            ang[f"UpperLeg_{side}"] = (pelvis, -hip)
            ang[f"LowerLeg_{side}"] = (pelvis, -shin)
            ang[f"Foot_{side}"] = (pelvis, -0.4 * shin)  # the foot follows the shin partly (ankle range ~35 deg)
            ang[f"Toes_{side}"] = (pelvis, -0.4 * shin)
            arm = -d(14.0) * math.sin(ph)  # opposite to the same side's leg
            elbow = d(12.0) + d(8.0) * max(0.0, -math.sin(ph))
            ang[f"UpperArm_{side}"] = (chest, -arm)
            ang[f"LowerArm_{side}"] = (chest, -(arm + elbow))
            ang[f"Hand_{side}"] = (chest, -(arm + elbow))
            ang[f"Shoulder_{side}"] = (chest, 0.0)
        for n in ("Chest", "Neck", "Head"):
            ang[n] = (chest, 0.0)
        ang["Hips"] = (pelvis, 0.0)
        ang["Spine"] = (0.5 * (pelvis + chest), 0.0)
        yaw = torch.tensor([ang.get(n, (0.0, 0.0))[0] for n in JOINTS], dtype=torch.float64)
        pitch = torch.tensor([ang.get(n, (0.0, 0.0))[1] for n in JOINTS], dtype=torch.float64)
        return quat_mul(quat_from_axis_angle(_Y, yaw), quat_from_axis_angle(_X, pitch))  # (J, 4)

    def pose(self, time_s: float) -> tuple[np.ndarray, np.ndarray]:
        phi = 2.0 * math.pi * self.cadence * time_s
        heading = (self.speed / self.radius) * time_s  # turning left around the circle
        Y = quat_from_axis_angle(_Y, torch.tensor(heading, dtype=torch.float64))  # (4,)
        G = quat_mul(Y.expand(NUM_JOINTS, 4), quat_mul(self._deltas(phi), self._S))  # (J, 4) world
        L = quat_mul(quat_conj(G[self._parents]), G)
        L[0] = G[0]
        # the circle's centre is to the walker's left (+X at heading 0)
        cx = self.radius * (1.0 - math.cos(heading))
        cz = self.radius * math.sin(heading)
        bob = -4.0 * math.sin(phi) ** 2  # lowest at double support
        sway = 1.5 * math.sin(phi)  # toward the stance leg
        root = np.array([cx + sway * math.cos(heading), STAND_HEIGHT - 2.0 + bob,
                         cz - sway * math.sin(heading)], np.float32)
        return L.numpy().astype(np.float32), root


class DemoSource(ClockedSource):
    """The procedural walk at `fps`, clearly labelled as a test signal."""

    kind = "demo"
    test_signal = True

    MIN_FPS, MAX_FPS = 1.0, 1000.0  # `demo:inf` divided by zero; `demo:100000` starved the loop

    def __init__(self, fps: float = 60.0, speed: float = 1.0) -> None:
        fps, speed = float(fps), float(speed)
        if not (math.isfinite(fps) and self.MIN_FPS <= fps <= self.MAX_FPS):
            raise ValueError(f"demo input: {fps:g} fps, expected {self.MIN_FPS:g}-{self.MAX_FPS:g}")
        if not (math.isfinite(speed) and 0.0 < speed <= 100.0):
            raise ValueError(f"demo input: speed {speed:g}, expected (0, 100]")
        super().__init__(fps, speed)
        self.walk = DemoWalk()
        self._fps = fps

    def frame(self, k: int):
        return self.walk.pose(k / self._fps)

    def describe(self) -> str:
        return f"demo walk (procedural TEST SIGNAL, {self._fps:.0f} fps)"
