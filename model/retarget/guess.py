"""Which joint of an unknown BVH plays which canonical role: profiles, a guesser, map files.

Order of evidence, strongest first:
  1. a user map file (JSON or TOML: role = "joint name"; roles as canonical or Unity names);
  2. `--from PROFILE`, or a built-in profile whose joint names the file carries (Bandai,
     CMU, the 19-joint captures, Unity/VRM names);
  3. the guesser: hierarchy first (the Hips is where two mirror-image limbs and the torso
     branch off; the chest is where two mirror-image arms and the neck branch off), then
     each chain (leg, arm, spine) is assigned in order by a small dynamic programme that
     scores joint names against synonyms ("thigh", "upleg", "LeftHip" -> UpperLeg, ...),
     with a structural prior (position along the chain, the hand where fingers fan out)
     so that rigs with meaningless names still map when their shape is humanoid.
Sides come from name tokens (left / L / Lft ...), else from +X = left in the rest pose.
A map that leaves a required role unplaced raises MappingError naming those roles.
"""
from __future__ import annotations

import json
import re

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the same parser as the tomli package
    import tomli as tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from umsd_live.model.motion.bvh import BvhSkeleton
from umsd_live.model.motion.skeleton import SkeletonError

from .profiles import REQUIRED, ROLE_PARENT, ROLES, Profile, get_profile, profile_names, role_name


class MappingError(SkeletonError):
    """No plausible map: `unplaced` lists the roles that could not be placed."""

    def __init__(self, message: str, unplaced: list[str] | None = None):
        super().__init__(message)
        self.unplaced = list(unplaced or [])


@dataclass
class RoleMap:
    roles: dict[str, str]  # role -> joint name
    source: str  # "profile cmu31", "guessed", "guessed + map file x.toml", ...
    profile: Profile | None = None  # the profile whose rest axes apply (None: the rig's zero pose)

    def as_toml(self) -> str:
        lines = [f"# joint map ({self.source}); edit and pass with --map", "[map]"]
        lines += [f'{r} = "{self.roles[r]}"' for r in ROLES if r in self.roles]
        lines += [f'# {r} = ""' for r in ROLES if r not in self.roles]
        return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- names

_SIDE = {"l": "L", "left": "L", "lf": "L", "lft": "L", "r": "R", "right": "R", "rt": "R", "rgt": "R"}
_NOISE = {"j", "bip", "joint", "jnt", "def", "mixamorig", "b", "bone", "c", "center", "ctrl", "character"}
_TOKEN = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+")

SYNONYMS: dict[str, dict[str, float]] = {
    "Hips": {"hips": 1.0, "pelvis": 1.0, "hip": 0.9, "cog": 0.5, "root": 0.2},
    "Spine": {"spine": 1.0, "abdomen": 1.0, "ab": 1.0, "spine0": 0.9, "spine01": 0.9, "waist": 0.8,
              "spinelower": 0.9, "torso": 0.7, "lowerback": 0.5, "back": 0.5},
    "Chest": {"chest": 1.0, "thorax": 1.0, "upperchest": 0.8, "spineupper": 0.8, "spine1": 0.6,
              "spine2": 0.6, "spine02": 0.6, "spine3": 0.5, "upperback": 0.6},
    "Neck": {"neck": 1.0, "neck01": 0.7, "neck1": 0.6, "neckbase": 0.9},
    "Head": {"head": 1.0, "skull": 0.8},
    "Shoulder": {"clavicle": 1.0, "collar": 1.0, "collarbone": 1.0, "clav": 1.0, "shoulder": 0.8},
    "UpperArm": {"upperarm": 1.0, "uparm": 1.0, "humerus": 1.0, "arm": 0.9, "shoulder": 0.6, "bicep": 0.8},
    "LowerArm": {"lowerarm": 1.0, "forearm": 1.0, "loarm": 1.0, "elbow": 0.9},
    "Hand": {"hand": 1.0, "wrist": 0.9, "palm": 0.7},
    "UpperLeg": {"upperleg": 1.0, "upleg": 1.0, "thigh": 1.0, "femur": 1.0, "hip": 0.7},
    "LowerLeg": {"lowerleg": 1.0, "loleg": 1.0, "calf": 1.0, "shin": 1.0, "knee": 0.9, "leg": 0.8},
    "Foot": {"foot": 1.0, "ankle": 1.0},
    "Toes": {"toes": 1.0, "toe": 1.0, "toebase": 1.0, "ball": 0.8},
}
_LEAFY = ("end", "site", "nub", "top", "tip")


def split_name(name: str) -> tuple[str | None, str]:
    """'mixamorig:LeftUpLeg' -> ('L', 'upleg'); 'Hand_R' -> ('R', 'hand'); 'Ab' -> (None, 'ab')."""
    base = name.rsplit(":", 1)[-1].rsplit("|", 1)[-1]
    toks = [t.lower() for t in _TOKEN.findall(base)]
    side = None
    body = []
    for t in toks:
        if t in _SIDE and side is None:
            side = _SIDE[t]
        elif t in _NOISE or (t.isdigit() and not body):
            continue
        else:
            body.append(t)
    return side, "".join(body)


def name_score(name: str, role: str) -> float:
    """How well a joint name fits a role, 0..1 (a sided name never fits a centre role)."""
    side, body = split_name(name)
    kind, _, want = role.partition("_")
    if (side is None) != (want == ""):
        return 0.0
    if want and side != want:
        return 0.0
    syn = SYNONYMS[kind]
    if body in syn:
        return syn[body]
    if any(body.endswith(x) for x in _LEAFY):
        return 0.0
    stripped = body.rstrip("0123456789")
    if stripped != body and stripped in syn:
        return 0.8 * syn[stripped]
    for s, v in syn.items():
        if len(s) >= 4 and body.startswith(s):
            return 0.25 * v
    return 0.0


# ---------------------------------------------------------------- hierarchy


@dataclass
class _Tree:
    skel: BvhSkeleton
    pos: np.ndarray  # (J, 3) zero-pose positions
    kids: list[list[int]]
    size: list[int]
    depth: list[int]

    @classmethod
    def of(cls, skel: BvhSkeleton) -> "_Tree":
        J = skel.num_joints
        pos = np.zeros((J, 3))
        for j, p in enumerate(skel.parents):
            pos[j] = skel.offsets[j] + (pos[p] if p >= 0 else 0.0)
        kids: list[list[int]] = [[] for _ in range(J)]
        for j, p in enumerate(skel.parents):
            if p >= 0:
                kids[p].append(j)
        size, depth = [1] * J, [0] * J
        for j in range(J - 1, 0, -1):
            p = skel.parents[j]
            size[p] += size[j]
            depth[p] = max(depth[p], depth[j] + 1)
        return cls(skel, pos, kids, size, depth)

    def branches(self, j: int) -> list[int]:
        return [c for c in self.kids[j] if self.depth[c] >= 1]

    def path(self, j: int) -> list[int]:
        """j, then down the deepest child each step."""
        out = [j]
        while self.kids[out[-1]]:
            out.append(max(self.kids[out[-1]], key=lambda k: (self.depth[k], self.size[k])))
        return out

    def subtree(self, j: int) -> list[int]:
        out, todo = [], [j]
        while todo:
            k = todo.pop()
            out.append(k)
            todo.extend(self.kids[k])
        return out

    def distinct(self, chain: list[int], tol: float) -> list[int]:
        """Joints of a chain that sit away from their parent (not zero-length helpers)."""
        return [j for j in chain if np.linalg.norm(self.skel.offsets[j]) > tol]


def _shape(t: _Tree, j: int) -> tuple:
    return (t.size[j], t.depth[j], round(float(sum(np.linalg.norm(t.skel.offsets[k]) for k in t.subtree(j))), 1))


def _mirror_pair(t: _Tree, cands: list[int]) -> tuple[int, int] | None:
    """The two branches most alike (same size, depth and total bone length): a limb pair."""
    best, pair = None, None
    for a in range(len(cands)):
        for b in range(a + 1, len(cands)):
            sa, sb = _shape(t, cands[a]), _shape(t, cands[b])
            cost = abs(sa[0] - sb[0]) + abs(sa[1] - sb[1]) + abs(sa[2] - sb[2]) / max(sa[2] + sb[2], 1e-9)
            if best is None or cost < best:
                best, pair = cost, (cands[a], cands[b])
    return pair


def _side_of(t: _Tree, branch: int) -> str | None:
    votes = [split_name(t.skel.names[k])[0] for k in t.subtree(branch)]
    l, r = votes.count("L"), votes.count("R")
    return "L" if l > r else "R" if r > l else None


def _sides(t: _Tree, pair: tuple[int, int], origin: int) -> dict[str, int]:
    a, b = pair
    sa, sb = _side_of(t, a), _side_of(t, b)
    if sa and sb and sa != sb:
        return {sa: a, sb: b}
    xa = np.mean(t.pos[t.subtree(a)][:, 0]) - t.pos[origin, 0]
    xb = np.mean(t.pos[t.subtree(b)][:, 0]) - t.pos[origin, 0]
    return {"L": a, "R": b} if xa >= xb else {"L": b, "R": a}  # right-handed, facing +Z: left is +X


def _assign(chain: list[int], roles: list[str], score) -> dict[str, int]:
    """Monotone assignment of ordered roles to ordered chain joints maximising the summed score
    (a role may stay unassigned; pairs scoring 0 are never made)."""
    n, m = len(chain), len(roles)
    best = np.zeros((n + 1, m + 1))
    for i in range(n - 1, -1, -1):
        for k in range(m - 1, -1, -1):
            s = score(chain[i], roles[k])
            take = s + best[i + 1, k + 1] if s > 0 else -1.0
            best[i, k] = max(best[i + 1, k], best[i, k + 1], take)
    out, i, k = {}, 0, 0
    while i < n and k < m:
        s = score(chain[i], roles[k])
        if s > 0 and abs(best[i, k] - (s + best[i + 1, k + 1])) < 1e-12:
            out[roles[k]] = chain[i]
            i, k = i + 1, k + 1
        elif abs(best[i, k] - best[i + 1, k]) < 1e-12:
            i += 1
        else:
            k += 1
    return out


PRIOR = 0.4  # weight of the structural prior against a full name match (1.0)


def _best_role(name: str) -> tuple[str, float]:
    return max(((r, name_score(name, r)) for r in ROLES), key=lambda x: x[1])


def _chain_score(t: _Tree, prior: dict[tuple[int, str], float]):
    def score(j: int, role: str) -> float:
        s = name_score(t.skel.names[j], role)
        if s == 0.0 and _best_role(t.skel.names[j])[1] >= 0.8:
            return 0.0  # the name clearly says something else: the shape alone does not overrule it
        return s + PRIOR * prior.get((j, role), 0.0)
    return score


def guess_roles(skel: BvhSkeleton) -> dict[str, int]:
    """Best-effort role -> joint index from names and hierarchy (may be partial; never raises)."""
    t = _Tree.of(skel)
    J = skel.num_joints
    tol = 1e-3 * max(float(np.linalg.norm(skel.offsets, axis=1).max()), 1e-9)
    # Hips: a joint named like them, else the first fork (the torso and a mirror pair of legs
    # branch there); the name wins because a rig without legs forks first at the chest
    forks = [j for j in range(J) if len(t.kids[j]) >= 3 and len(t.branches(j)) >= 2]
    named = [j for j in range(J) if name_score(skel.names[j], "Hips") >= 0.9]
    if not forks and not named:
        return {}
    hips = named[0] if named else min(forks)
    roles: dict[str, int] = {"Hips": hips}
    legs = _mirror_pair(t, t.branches(hips)) if len(t.branches(hips)) >= 3 else ()
    for s, b in (_sides(t, legs, hips).items() if legs else ()):
        chain = t.path(b)
        d = t.distinct(chain, tol)
        prior = {(j, f"{r}_{s}"): 1.0 for j, r in zip(d, ("UpperLeg", "LowerLeg", "Foot", "Toes"))}
        roles.update(_assign(chain, [f"{r}_{s}" for r in ("UpperLeg", "LowerLeg", "Foot", "Toes")],
                             _chain_score(t, prior)))
    torso_c = [c for c in t.kids[hips] if c not in legs]
    if not torso_c:
        return roles
    torso = max(torso_c, key=lambda c: (t.size[c], t.depth[c]))
    # walk up the torso: the chest is where a mirror pair of arms and the neck branch off
    chain, chest, arms, j = [], None, None, torso
    while True:
        chain.append(j)
        if chest is None and len(t.kids[j]) >= 3 and len(t.branches(j)) >= 2:
            chest, arms = j, _mirror_pair(t, t.branches(j))
            rest = [c for c in t.kids[j] if c not in arms]
            j = max(rest, key=lambda c: (t.depth[c], t.size[c]))
            continue
        if not t.kids[j]:
            break
        j = max(t.kids[j], key=lambda k: (t.depth[k], t.size[k]))
    prior: dict[tuple[int, str], float] = {}
    if chest is not None:
        prior[(chest, "Chest")] = 1.0
        below = t.distinct(chain[:chain.index(chest)], tol)
        above = t.distinct(chain[chain.index(chest) + 1:], tol)
        if below:
            prior[(below[0], "Spine")] = 1.0
        if len(above) >= 2:
            prior[(above[0], "Neck")] = 1.0
        if above:
            prior[(above[-1], "Head")] = 1.0
    roles.update(_assign(chain, ["Spine", "Chest", "Neck", "Head"], _chain_score(t, prior)))
    if arms is None:
        return roles
    for s, b in _sides(t, arms, chest).items():
        chain = t.path(b)
        fan = [j for j in chain if len(t.kids[j]) >= 2]
        d = t.distinct(chain, tol)
        hand = fan[0] if fan else (d[-1] if d else chain[-1])
        before = [j for j in chain[:chain.index(hand)] if j in d or j == chain[0]]
        prior = {(hand, f"Hand_{s}"): 1.0}
        for j, r in zip(reversed(before), ("LowerArm", "UpperArm", "Shoulder")):
            prior[(j, f"{r}_{s}")] = 1.0
        roles.update(_assign(chain, [f"{r}_{s}" for r in ("Shoulder", "UpperArm", "LowerArm", "Hand")],
                             _chain_score(t, prior)))
    return roles


# ---------------------------------------------------------------- profiles and map files


def detect_profile(skel: BvhSkeleton) -> Profile | None:
    """The built-in profile whose role joints all appear, with consistent ancestry, in skel."""
    best = None
    for name in profile_names():
        p = get_profile(name)
        if all(n in skel.names for n in p.roles.values()):
            roles = {r: skel.names.index(n) for r, n in p.roles.items()}
            if not hierarchy_problems(skel, roles) and (best is None or len(p.roles) > len(best.roles)):
                best = p
    return best


def hierarchy_problems(skel: BvhSkeleton, roles: dict[str, int]) -> list[str]:
    """Roles whose joint is not below the joint of their nearest mapped ancestor role."""
    out = []
    for r, j in roles.items():
        a = ROLE_PARENT[r]
        while a is not None and a not in roles:
            a = ROLE_PARENT[a]
        if a is None:
            continue
        k, anc = skel.parents[j], roles[a]
        while k >= 0 and k != anc:
            k = skel.parents[k]
        if k != anc:
            out.append(f"{r}={skel.names[j]} is not below {a}={skel.names[anc]}")
    return out


def load_map_file(path: str | Path) -> dict[str, str | None]:
    """role -> joint name ('' or null: the rig has no such joint). JSON or TOML, flat or under [map]."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise MappingError(f"{path}: cannot read map file: {e.strerror}") from None
    try:
        data = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as e:
        raise MappingError(f"{path}: not valid {'JSON' if path.suffix.lower() == '.json' else 'TOML'}: {e}") from None
    if isinstance(data, dict) and isinstance(data.get("map"), dict):
        data = data["map"]
    if not isinstance(data, dict):
        raise MappingError(f"{path}: expected a table of role = \"joint name\"")
    out: dict[str, str | None] = {}
    for k, v in data.items():
        r = role_name(k)
        if r is None:
            raise MappingError(f"{path}: unknown role {k!r}; use canonical names ({', '.join(ROLES)}) "
                               f"or Unity HumanBodyBones names")
        if v is not None and not isinstance(v, str):
            raise MappingError(f"{path}: {k} must map to a joint name string, got {v!r}")
        out[r] = v or None
    return out


def resolve_map(skel: BvhSkeleton, source_profile: str | Profile | None = None,
                map_file: str | Path | None = None, where: str = "") -> RoleMap:
    """The role map for a source skeleton (see the module docstring for the order of evidence)."""
    where = where or "skeleton"
    prof = get_profile(source_profile) if isinstance(source_profile, str) else source_profile
    if prof is not None:
        missing = [n for n in prof.roles.values() if n not in skel.names]
        if missing:
            raise MappingError(f"{where}: not a {prof.name} skeleton; missing joints {', '.join(missing)}")
        idx, how = {r: skel.names.index(n) for r, n in prof.roles.items()}, f"profile {prof.name}"
    else:
        prof = detect_profile(skel)
        if prof is not None:
            idx, how = {r: skel.names.index(n) for r, n in prof.roles.items()}, f"profile {prof.name} (names)"
        else:
            idx, how = guess_roles(skel), "guessed from names and hierarchy"
    if map_file is not None:
        user = load_map_file(map_file)
        for r, n in user.items():
            if n is not None and n not in skel.names:
                raise MappingError(f"{map_file}: {r} = {n!r} is not a joint of {where} "
                                   f"(joints: {', '.join(skel.names)})")
        for r, n in user.items():
            idx.pop(r, None)
            if n is not None:
                j = skel.names.index(n)
                idx = {k: v for k, v in idx.items() if v != j}
                idx[r] = j
        how += f" + map file {Path(map_file).name}"
        if prof is not None and any(idx.get(r) != skel.names.index(n) for r, n in prof.roles.items()):
            prof = None  # the map moved a profile joint: its rest axes no longer describe the rig
    unplaced = [r for r in REQUIRED if r not in idx]
    if unplaced:
        used = set(idx.values())
        left = [n for j, n in enumerate(skel.names) if j not in used]
        raise MappingError(
            f"{where}: no plausible humanoid map ({how}); could not place: {', '.join(unplaced)}. "
            f"Joints left unassigned: {', '.join(left) or '(none)'}. Pass --from PROFILE "
            f"({', '.join(profile_names())}) or a --map file (role = \"joint\"; see umsd retarget --print-map)",
            unplaced)
    bad = hierarchy_problems(skel, idx)
    if bad:
        raise MappingError(f"{where}: the joint map contradicts the hierarchy ({how}): {'; '.join(bad)}")
    return RoleMap({r: skel.names[j] for r, j in idx.items()}, how, prof)
