"""Which joints of a skeleton make up a human body: hips, spine, head, arms and legs.

Pure numpy, no I/O. Two ways, the first that finds the whole body wins:

* **Names**, as the common conventions write them: Mixamo (``mixamorig:LeftUpLeg``), CMU BVH
  (``LeftUpLeg``, ``LHipJoint``) and ASF (``lfemur``), Unreal (``thigh_l``), Blender
  (``thigh.L``, ``DEF-upper_arm.L``), VRM/Unity (``LeftUpperLeg``), 3ds Max Biped
  (``Bip01 L Thigh``), Daz (``lThighBend``). A name is split into words (``LeftUpLeg`` ->
  left, up, leg); a side word (left/l, right/r, or an ``l``/``r`` glued to a part word) and a
  part word (thigh, shin, foot, arm, hand, finger, ...) put a joint in a limb; head, neck, eye,
  jaw in the head; spine, chest, back in the spine; hips or pelvis is the hips.
* **Topology**, for names that say nothing, on the rest pose (Y up): the hips are the first
  joint from the root with two subtrees reaching down to the feet (the lowest joints, the
  legs) and one going up (the spine); the chest is the first joint up the spine with a subtree
  on either side (the arms, left at +x as a glTF figure facing +z has it) and one above (the
  head). A figure with all seven groups found this way is taken as a human body.

The complete humanoid map (every bone by role) is not made here; the groups are enough to
say whether a motion covers the body and whether a skeleton is a standing human figure, and
so in which unit (metres, centimetres, inches ...) a figure's lengths are (:func:`guess_scale`).
"""

from __future__ import annotations

import re

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import transforms

GROUPS = ("hips", "spine", "head", "left arm", "right arm", "left leg", "right leg")

_LEG = ("thigh", "upleg", "leg", "knee", "calf", "shin", "tibia", "femur", "foot", "ankle",
        "toe", "heel", "hip", "ball")
_ARM = ("clavicle", "clav", "collar", "shoulder", "shldr", "arm", "elbow", "wrist", "hand",
        "humerus", "radius", "ulna", "finger", "thumb", "index", "middle", "ring", "pinky",
        "little", "palm", "carpal")
_HEAD = ("head", "neck", "skull", "eye", "jaw", "face", "nose", "ear", "mouth", "brow",
         "tongue", "teeth", "lip", "cheek", "chin")
_SPINE = ("spine", "chest", "torso", "abdomen", "back", "waist", "thorax", "belly", "stomach",
          "ribs", "abdomen")
_HIPS = ("hips", "hip", "pelvis", "cog")
_WORDS = re.compile(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+|\d+")


def _words(name: str) -> list[str]:
    base = re.split(r"[:|]", name)[-1]
    return [w.lower() for w in _WORDS.findall(base)]


def _has(words: list[str], parts: tuple[str, ...]) -> bool:
    return any(w.startswith(parts) or w.endswith(parts) for w in words)


def group_of_name(name: str) -> str | None:
    """The body group (one of :data:`GROUPS`) a joint's name puts it in, or None."""
    words = [w for w in _words(name) if not w.isdigit()]
    side = None
    rest = []
    for w in words:
        if w in ("left", "l"):
            side = "left"
        elif w in ("right", "r"):
            side = "right"
        elif (w[:1] in ("l", "r") and len(w) > 3 and w[1:].startswith(_LEG + _ARM)
              and not w.startswith(_LEG + _ARM + _HEAD + _SPINE)):
            side = "left" if w[0] == "l" else "right"  # CMU ASF: lfemur, rhumerus
            rest.append(w[1:])
        else:
            rest.append(w)
    if _has(rest, _HEAD):
        return "head"
    if side is not None:
        if _has(rest, _ARM):
            return f"{side} arm"
        if _has(rest, _LEG):
            return f"{side} leg"
        return None
    if _has(rest, _SPINE):
        return "spine"
    if any(w in _HIPS for w in rest):
        return "hips"
    return None


def _by_names(names: list[str]) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    for j, n in enumerate(names):
        g = group_of_name(n or "")
        if g is not None:
            out.setdefault(g, []).append(j)
    return out


class _Tree:
    """Per-subtree extents of a skeleton's rest pose, each in one pass over the nodes (a deep
    chain costs no more than a wide tree)."""

    def __init__(self, parents: NDArray[np.int64], rest: NDArray[np.float64]) -> None:
        n = parents.shape[0]
        self.parents, self.x, self.y = parents, rest[:, 0], rest[:, 1]
        self.children: list[list[int]] = [[] for _ in range(n)]
        for j, p in enumerate(parents.tolist()):
            if p >= 0:
                self.children[p].append(j)
        ymin, ymax = self.y.tolist(), self.y.tolist()
        xmin, xmax, xsum = self.x.tolist(), self.x.tolist(), self.x.tolist()
        size = [1] * n
        par = parents.tolist()
        for j in range(n - 1, -1, -1):  # children come after their parents
            p = par[j]
            if p >= 0:
                ymin[p] = min(ymin[p], ymin[j])
                ymax[p] = max(ymax[p], ymax[j])
                xmin[p] = min(xmin[p], xmin[j])
                xmax[p] = max(xmax[p], xmax[j])
                xsum[p] += xsum[j]
                size[p] += size[j]
        self.ymin, self.ymax, self.xmin, self.xmax = ymin, ymax, xmin, xmax
        self.xsum, self.size = xsum, size

    def members(self, roots: dict[str, int]) -> dict[str, list[int]]:
        """The nodes of each named subtree (``{group: its root}``), in index order."""
        label: list[str | None] = [None] * len(self.parents)
        for g, r in roots.items():
            label[r] = g
        out: dict[str, list[int]] = {g: [] for g in roots}
        for j, p in enumerate(self.parents.tolist()):
            if label[j] is None and p >= 0:
                label[j] = label[p]
            if label[j] is not None:
                out[label[j]].append(j)  # type: ignore[index]
        return out


def _by_topology(parents: NDArray[np.int64], rest: NDArray[np.float64]) -> dict[str, list[int]]:
    """The seven groups found from the tree and the rest positions (N, 3), or {}."""
    n = parents.shape[0]
    height = float(np.ptp(rest[:, 1])) if n else 0.0
    forks = np.bincount(parents[parents >= 0], minlength=n) >= 3
    if n < 7 or not height > 0.0 or not forks.any():  # no joint the legs and spine leave
        return {}
    tree = _Tree(parents, rest)
    y = tree.y
    bottom, top = float(y.min()), float(y.max())
    for hips in range(n):
        kids = tree.children[hips]
        if len(kids) < 3:
            continue
        legs = [c for c in kids if tree.ymin[c] < bottom + 0.1 * height
                and tree.ymax[c] <= y[hips] + 0.05 * height]
        ups = [c for c in kids if tree.ymax[c] > top - 0.1 * height and c not in legs]
        if len(legs) != 2 or len(ups) != 1:
            continue
        found = _upper_body(tree, ups[0], height)
        if found is None:
            continue
        spine, neck, arm_l, arm_r = found
        leg_l, leg_r = sorted(legs, key=lambda c: -tree.xsum[c] / tree.size[c])
        groups = tree.members({"head": neck, "left arm": arm_l, "right arm": arm_r,
                               "left leg": leg_l, "right leg": leg_r})
        return {"hips": [hips], "spine": spine, **groups}
    return {}


def _upper_body(tree: _Tree, start: int, height: float
                ) -> tuple[list[int], int, int, int] | None:
    """From the spine's first joint up: (spine joints, the neck, the left and right arms)."""
    spine = []
    j = start
    x = tree.x
    while True:
        spine.append(j)
        kids = tree.children[j]
        sides = [c for c in kids
                 if max(tree.xmax[c] - x[j], x[j] - tree.xmin[c]) > 0.12 * height]
        lefts = [c for c in sides if tree.xsum[c] / tree.size[c] > x[j]]
        rights = [c for c in sides if tree.xsum[c] / tree.size[c] < x[j]]
        if lefts and rights:
            up = [c for c in kids if c not in sides]
            if len(up) != 1:
                return None
            arm_l = max(lefts, key=lambda c: tree.size[c])
            arm_r = max(rights, key=lambda c: tree.size[c])
            return spine, up[0], arm_l, arm_r
        if len(kids) != 1:
            return None
        j = kids[0]


def body_groups(names: list[str], parents: ArrayLike, rest: ArrayLike) -> dict[str, list[int]]:
    """The body groups of a skeleton: ``{group: [joint, ...]}`` for the groups found.

    Parameters
    ----------
    names : N joint names.
    parents : (N,) parent indices, -1 for roots, parents first.
    rest : (N, 3) rest world positions, Y up.

    Returns
    -------
    dict
        Keys from :data:`GROUPS`. By names when they find all seven groups, else by topology
        when it finds them; else what the names found (possibly nothing).
    """
    par = np.asarray(parents, dtype=np.int64).reshape(-1)
    pos = np.asarray(rest, dtype=np.float64).reshape(-1, 3)
    named = _by_names(list(names))
    if "hips" not in named and all(g in named for g in GROUPS if g != "hips"):
        hips = _common_ancestor(par, [named["left leg"][0], named["right leg"][0],
                                      named["spine" if "spine" in named else "head"][0]])
        if hips is not None:
            named["hips"] = [hips]
    if all(g in named for g in GROUPS):
        return named
    shaped = _by_topology(par, pos)
    return shaped or named


def _common_ancestor(parents: NDArray[np.int64], joints: list[int]) -> int | None:
    def chain(j: int) -> list[int]:
        out = []
        while j >= 0:
            out.append(j)
            j = int(parents[j])
        return out

    common = set(chain(joints[0]))
    for j in joints[1:]:
        common &= set(chain(j))
    return max(common) if common else None


def is_human(groups: dict[str, list[int]]) -> bool:
    """True when every group of :data:`GROUPS` was found: a whole human body."""
    return all(g in groups for g in GROUPS)


def is_standing(groups: dict[str, list[int]], rest: ArrayLike) -> bool:
    """True for a whole body (:func:`is_human`) standing up along +y at rest: its head above
    the hips and its feet below them, each by more than a quarter of the figure's largest
    extent (a figure lying down, such as a Z-up file read as Y-up, is not)."""
    if not is_human(groups):
        return False
    pos = np.asarray(rest, dtype=np.float64).reshape(-1, 3)
    size = float(np.ptp(pos, axis=0).max())
    hips = float(pos[groups["hips"], 1].mean())
    head = float(pos[groups["head"], 1].max())
    feet = max(float(pos[groups[leg], 1].min()) for leg in ("left leg", "right leg"))
    return size > 0.0 and head - hips > 0.25 * size and hips - feet > 0.25 * size


# -- the unit of a human figure ---------------------------------------------------------------

#: Units figures come in, by the factor that takes them to metres. CMU's motion capture
#: (the cgspeed BVH conversion of its ASF/AMC) measures in inches / 0.45.
UNITS = (("metres", 1.0), ("CMU units (inches / 0.45)", 0.0254 / 0.45), ("inches", 0.0254),
         ("centimetres", 0.01), ("millimetres", 0.001))
#: Heights (m) of a standing human figure: a unit is guessed only when it puts the figure here.
HUMAN_HEIGHT = (0.9, 2.3)
TYPICAL_HEIGHT = 1.7  # m; of two units that both fit, the one nearer this wins


def rest_height(names: list[str], parents: ArrayLike, offsets: ArrayLike,
                up: str = "y") -> tuple[float, bool]:
    """The rest pose's height (extent along the up axis, in the skeleton's units) and whether
    the skeleton is a whole human body standing up (:func:`is_standing`).

    ``offsets`` (N, 3) are the joints' rest translations from their parents (``parents`` (N,),
    -1 for roots, parents first) with no rest rotation, as a BVH file's OFFSETs are;
    ``up`` is ``'y'``, or ``'z'`` for a Z-up skeleton.
    """
    par = np.asarray(parents, dtype=np.int64).reshape(-1)
    world = np.array(offsets, dtype=np.float64).reshape(-1, 3)
    for j, p in enumerate(par):
        if p >= 0:
            world[j] += world[p]
    if up == "z":
        world = world @ transforms.y_up_from_z_up()[:3, :3].T
    height = float(np.ptp(world[:, 1])) if world.size else 0.0
    return height, is_standing(body_groups(list(names), par, world), world)


def guess_scale(names: list[str], parents: ArrayLike, offsets: ArrayLike, *, up: str = "y",
                where: str = "") -> tuple[float, str | None]:
    """The scale to metres of a human figure, and a note saying so (None: 1, no note).

    A skeleton (as :func:`rest_height` takes it) that is a whole human body standing up (by
    its joints' names or its shape, with its head above the hips and its feet below them) and
    whose rest pose is :data:`HUMAN_HEIGHT` tall in one of :data:`UNITS` (the one nearest
    :data:`TYPICAL_HEIGHT` when several fit) is taken to be in that unit. Figures already in
    metres, and skeletons that are not a human body, keep their units. The note begins with
    ``where`` (the file).
    """
    height, human = rest_height(names, parents, offsets, up)
    if not human or height <= 0.0:
        return 1.0, None
    lo, hi = HUMAN_HEIGHT
    fits = [(abs(np.log(height * f / TYPICAL_HEIGHT)), unit, f) for unit, f in UNITS
            if lo <= height * f <= hi]
    if not fits:
        return 1.0, None
    _, unit, factor = min(fits)
    if factor == 1.0:
        return 1.0, None
    return factor, (f"{where}: a human figure {height:.4g} units tall, taken as {unit}: "
                    f"scaled by {factor:.6g} to {height * factor:.3g} m; --scale 1 keeps the "
                    "file's units")
