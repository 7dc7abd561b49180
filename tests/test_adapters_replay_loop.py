"""A looping BVH replay walks on across its seams, and its travel wraps back before the wire
schema's root limit: the soak's looped walk passed 1 km after 13 min and every later frame was
refused by the subscribers (adapters/pose_schema.MAX_ROOT_CM)."""
import numpy as np

from umsd_live.adapters.pose_schema import MAX_ROOT_CM
from umsd_live.adapters.replay import WRAP_CM, BvhReplaySource


def _walk(bandai_d2):
    return sorted(bandai_d2.glob("dataset-2_walk_*.bvh"))[0]


def test_seams_continue_the_travel_and_the_wrap_stays_under_the_limit(bandai_d2):
    src = BvhReplaySource(str(_walk(bandai_d2)))
    T = src.motion.num_frames
    step = np.linalg.norm(src._loop_shift)
    assert step > 10.0  # a walk travels: the wrap is what is tested, not a clip standing still
    # across a seam the root moves about one frame's step, not back to the clip's start
    _, a = src.frame(T - 1)
    _, b = src.frame(T)
    per_frame = np.median(np.linalg.norm(np.diff(src.motion.root_pos[:, [0, 2]], axis=0), axis=1))
    assert np.linalg.norm((b - a)[[0, 2]]) < 5 * per_frame + 1.0
    # an hour of frames at the clip's rate: never beyond WRAP_CM plus the clip's own extent
    extent = np.abs(src.motion.root_pos).max()
    ks = np.arange(0, int(3600 * src.motion.fps), 97)
    far = max(np.abs(src.frame(int(k))[1]).max() for k in ks)
    assert far <= WRAP_CM + extent + step
    assert far < MAX_ROOT_CM
    # it really wraps: the loop after the last one kept is back at the start's position
    _, first = src.frame(0)
    _, back = src.frame(src._wrap * T)
    assert np.allclose(back, first, atol=1e-3)
    # and the loop before it is far along its path (most of WRAP_CM away)
    _, last = src.frame((src._wrap - 1) * T)
    assert np.linalg.norm((last - first)[[0, 2]]) > 0.5 * WRAP_CM
