"""Foot locking: planted feet stay where they were put down.

Dimension legend: ``n`` dancers, ``t`` frames; poses are SMPL axis-angle (n, t, 72), the root
translation (n, t, 3) metres, contacts (n, t, 2) booleans per leg (left, right).

For each leg and each stretch of frames in contact with its ankle down (within
:data:`RELEASE_LIFT_M` of its floor), the ankle's world position is held at the stretch's mean;
over :data:`BLEND_FRAMES` frames before and after, the held point is blended in and out with a
smoothstep (vertically, the contact's correction is, so that a lift keeps its shape). The hold
is on a leash: a held ankle stays within :data:`HOLD_LEASH_M` (horizontally) of where the
generated motion put it, and slides with the body beyond that. Without the leash, a foot held
while the body travels on must jump back to its own path when the contact ends, and between two
contacts a few frames apart it jumps from one held point to the next: measured on the shipped
model's dances, ankles peaked at 10.6 m/s (the data's at 3.7) and 2.2 % of frames moved faster
than 2 m/s (the data: 0.8 %); with a 5 cm leash, 4.1 m/s and 1.4 %, for a little more skating
(1.62 -> 1.78 cm/frame). Then, per frame:

1. the pelvis is lowered where a held ankle is out of the leg's reach (the drop is spread
   over neighbouring frames), so the root height agrees with the planted feet;
2. two-bone IK on the SMPL leg chain (hip -> knee -> ankle) puts the ankle on its target:
   the knee stays in the plane of the hip, the target and the original knee (so it bends
   the same way), the bone lengths are kept exactly, and the ankle keeps its world
   orientation, so the foot does not turn.

The match engine's clips come with the data's planted toes, which do not move at all, so for them the toe is
held instead (``toe_contact``): the whole foot moves by the toe's correction, the toe stands on the floor, the
hold starts on the frame the foot lands on (:func:`with_touchdown`), there is no leash, and the solve runs in
float64 (``exact``).

Nothing else of the pose changes: only the hip, knee and ankle rotations of a leg that is
locked (or blending) at that frame, and the root height where a drop is needed.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.ndimage import gaussian_filter1d, maximum_filter1d

from troupe import skeleton
from troupe.constants import HORIZONTAL

#: (hip, knee, ankle, toe) joint indices of the left and the right leg.
LEGS: tuple[tuple[int, int, int, int], ...] = ((1, 4, 7, 10), (2, 5, 8, 11))
#: Frames over which a lock blends in before a contact and out after it.
BLEND_FRAMES = 4
#: Shortest contact (frames) that is locked; shorter flickers are left alone.
MIN_CONTACT_FRAMES = 2
#: Farthest (m, horizontally) a held ankle is kept from its own generated position (module docstring).
HOLD_LEASH_M = 0.05
#: A leg whose ankle is more than this (m) above its floor (the 2nd percentile of that ankle's
#: heights over the dance, :func:`lifted`) is not held, whatever the contacts say: the generated motion has lifted it. The contact
#: test (that of the training labels, :meth:`troupe.motion.MotionLayout.foot_contacts`: under 10 cm
#: and slower than 0.4 m/s) also passes a foot that rises slowly a few centimetres, and holding it
#: at its contact's mean height flattened the lift. Measured on the shipped model's dances (asc-music's
#: three songs, 8 dancers x 60 s, :file:`benchmarks/motion.py`'s yardstick): 26-37 steps a minute with
#: every contact held, 58-63 with this release; planted-foot skate 0.64-0.80 -> 0.72-0.88 cm/frame;
#: airborne frames unchanged. 2 cm released more steps on one song and fewer on another, with more
#: skate; 4 cm released fewer (see docs/experiments.md).
RELEASE_LIFT_M = 0.03
#: Largest pelvis drop (m) used to reach a held foot.
MAX_DROP_M = 0.15
_REACH = 0.999  # the leg is never fully straightened (IK is singular there)


def leg_contacts(foot_contacts: np.ndarray) -> np.ndarray:
    """Per-leg contact (n, t, 2) bool from per-joint contacts (n, t, 4) in the order of
    :data:`troupe.skeleton.FOOT_JOINTS` (l_ankle, r_ankle, l_foot, r_foot): a leg is in
    contact when its ankle or its toe is."""
    c = np.asarray(foot_contacts) > 0.5
    order = {j: i for i, j in enumerate(skeleton.FOOT_JOINTS)}
    return np.stack([c[..., order[a]] | c[..., order[f]] for _, _, a, f in LEGS], axis=-1)


def toe_contacts(foot_contacts: np.ndarray) -> np.ndarray:
    """Per-leg toe contact (n, t, 2) bool (left, right) from per-joint contacts (n, t, 4) in the order of
    :data:`troupe.skeleton.FOOT_JOINTS`."""
    c = np.asarray(foot_contacts) > 0.5
    order = {j: i for i, j in enumerate(skeleton.FOOT_JOINTS)}
    return np.stack([c[..., order[f]] for _, _, _, f in LEGS], axis=-1)


def detect_contacts(predicted: np.ndarray, joints: np.ndarray, fps: int, threshold: float = 0.5) -> np.ndarray:
    """Per-leg contact (n, t, 2) bool of a generated dance.

    A foot joint is in contact where the model predicts it (``predicted`` (n, t, 4) >= ``threshold``,
    in the order of :data:`troupe.skeleton.FOOT_JOINTS`) or where the generated motion itself passes
    the test that made the training labels (:meth:`troupe.motion.MotionLayout.foot_contacts`: below
    the contact height and slower than the contact speed). The second half catches what an
    under-confident model misses (a small model regresses the 0/1 labels towards their mean).
    """
    from troupe.motion import MotionLayout

    layout = MotionLayout(fps=int(fps))
    with torch.no_grad():
        moving = layout.foot_contacts(torch.as_tensor(np.asarray(joints, np.float32))).numpy()
    return leg_contacts(np.maximum(np.asarray(predicted) >= threshold, moving > 0.5).astype(np.float32))


def lifted(ankle_height: np.ndarray, release: float = RELEASE_LIFT_M) -> np.ndarray:
    """(n, t, 2) bool: the ankle, world height (n, t, 2) m, is more than ``release`` m above its floor,
    the 2nd percentile of that ankle's heights over the dance."""
    h = np.asarray(ankle_height)
    if h.shape[1] == 0:
        return np.zeros(h.shape, bool)
    return h - np.percentile(h, 2, axis=1, keepdims=True) > release


def with_touchdown(held: np.ndarray) -> np.ndarray:
    """``held`` (n, t, 2) bool with the frame before and after each held stretch: the frame the foot comes
    down on and the one it leaves from are held too, so the lock's blend falls in the air (a blend on the
    floor slides the foot; the data's feet come down onto the spot they stay on)."""
    out = held.copy()
    out[:, 1:] |= held[:, :-1]
    out[:, :-1] |= held[:, 1:]
    return out


def _drop_short(c: np.ndarray, min_len: int) -> np.ndarray:
    """``c`` (m, t) bool without runs of True shorter than ``min_len``."""
    out = c.copy()
    for row in range(c.shape[0]):
        x = np.concatenate(([False], c[row], [False])).astype(np.int8)
        edges = np.flatnonzero(np.diff(x))
        for s, e in zip(edges[::2], edges[1::2]):
            if e - s < min_len:
                out[row, s:e] = False
    return out


def lock_targets(ankles: np.ndarray, contact: np.ndarray, blend: int = BLEND_FRAMES,
                 min_len: int = MIN_CONTACT_FRAMES, height: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Held ankle positions and their weights.

    Args:
        ankles: world ankle positions (m, t, 3), one row per leg of a dancer.
        contact: (m, t) bool.
        height: the held height (m) of every contact (None: each contact's mean height).

    Returns:
        (targets (m, t, 3), weight (m, t) in [0, 1]): inside a contact the target is the
        contact's mean position with weight 1; ``blend`` frames either side keep the nearest
        contact's target horizontally, with a smoothstep weight, and vertically the ankle's own
        height moved by the correction the contact needed at its nearest frame, so that a foot
        lifting off or coming down keeps the shape of its lift (pulled towards the contact's
        height instead, the start and end of every lift were cut: measured on the shipped
        model's dances, asc-music's three songs, 8 dancers x 60 s, 58.5-62.5 steps a minute
        against 62.0-65.0, skate 0.72-0.88 against 0.68-0.83 cm/frame); elsewhere weight 0.
    """
    m, t = contact.shape
    c = _drop_short(np.asarray(contact, bool), min_len)
    starts = c & ~np.concatenate((np.zeros((m, 1), bool), c[:, :-1]), axis=1)
    label = np.cumsum(starts, axis=1) * c  # 1, 2, ... per contact of a row; 0 outside
    key = (np.arange(m)[:, None] * (t + 1) + label)[c]
    size = np.bincount(key, minlength=m * (t + 1)).astype(np.float64)
    held = np.zeros((m * (t + 1), 3))
    for k in range(3):
        held[:, k] = np.bincount(key, weights=ankles[..., k][c], minlength=m * (t + 1))
    held /= np.maximum(size, 1)[:, None]
    if height is not None:
        held[:, 1] = height
    # the nearest contact frame before and after every frame
    idx = np.broadcast_to(np.arange(t), (m, t))
    prev = np.maximum.accumulate(np.where(c, idx, -10 * t), axis=1)
    nxt = np.flip(np.minimum.accumulate(np.flip(np.where(c, idx, 11 * t), 1), axis=1), 1)
    use_prev = (idx - prev) <= (nxt - idx)
    near = np.where(use_prev, prev, nxt)
    dist = np.abs(idx - near)
    x = np.clip(1.0 - dist / (blend + 1.0), 0.0, 1.0)
    weight = np.where(dist == 0, 1.0, x * x * (3 - 2 * x))
    near = np.clip(near, 0, t - 1)
    near_label = np.take_along_axis(label, near, axis=1)
    weight = np.where(near_label > 0, weight, 0.0)
    targets = held[np.arange(m)[:, None] * (t + 1) + near_label]
    own = np.asarray(ankles[..., 1], np.float64)
    edge = np.take_along_axis(own, near, axis=1)  # the ankle's height at the nearest contact frame
    targets[..., 1] = np.where(c, targets[..., 1], targets[..., 1] + own - edge)
    return targets.astype(np.float32), weight.astype(np.float32)


def leashed(offset: np.ndarray, leash: float | None) -> np.ndarray:
    """``offset`` (..., 3) metres with its horizontal part shortened to at most ``leash`` (its
    vertical part kept); None returns it unchanged."""
    if leash is None:
        return offset
    horizontal = offset[..., list(HORIZONTAL)]
    norm = np.linalg.norm(horizontal, axis=-1, keepdims=True)
    out = offset.copy()
    out[..., list(HORIZONTAL)] = horizontal * np.minimum(1.0, leash / np.maximum(norm, 1e-12))
    return out


def _rotation_between(u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Smallest rotations (..., 3, 3) taking directions ``u`` to ``v`` (..., 3)."""
    u = u / u.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    v = v / v.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    axis = torch.cross(u, v, dim=-1)
    sin = axis.norm(dim=-1, keepdim=True)
    cos = (u * v).sum(-1, keepdim=True).clamp(-1.0, 1.0)
    angle = torch.atan2(sin, cos)
    # antiparallel: any axis perpendicular to u
    other = torch.where(u[..., :1].abs() < 0.9, u.new_tensor([1.0, 0.0, 0.0]), u.new_tensor([0.0, 1.0, 0.0]))
    fallback = torch.cross(u, other.expand_as(u), dim=-1)
    axis = torch.where(sin > 1e-7, axis / sin.clamp_min(1e-12), fallback / fallback.norm(dim=-1, keepdim=True))
    axis = torch.where((sin <= 1e-7) & (cos > 0), torch.zeros_like(axis), axis)
    return skeleton.axis_angle_to_matrix(axis * angle)


def _reach_drop(hips: np.ndarray, targets: np.ndarray, weight: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """Pelvis drop (n, t) >= 0 so that every weighted target is within ``reach`` of its hip.

    ``hips``, ``targets`` (n, t, 2, 3); ``weight`` (n, t, 2); ``reach`` (2,) metres per leg."""
    v = targets - hips  # (n, t, 2, 3); lowering the hip by dy adds dy to v_y
    r = reach * _REACH
    sq = (v ** 2).sum(-1)
    disc = v[..., 1] ** 2 - (sq - r ** 2)
    dy = -v[..., 1] - np.sqrt(np.maximum(disc, 0.0))
    need = (sq > r ** 2) & (weight > 0)
    dy = np.where(need, np.where(disc >= 0, dy, -v[..., 1]), 0.0)
    drop = np.clip(dy, 0.0, MAX_DROP_M).max(-1)  # (n, t)
    return gaussian_filter1d(maximum_filter1d(drop, size=5, axis=1), sigma=1.5, axis=1)


def two_bone_ik(rot: torch.Tensor, glob: torch.Tensor, joints: torch.Tensor, leg: tuple[int, int, int, int],
                target: torch.Tensor) -> torch.Tensor:
    """Local rotations with one leg solved so its ankle reaches ``target``.

    Args:
        rot: local rotation matrices (..., 24, 3, 3); glob: their global rotations; joints:
            world joint positions (..., 24, 3) from the same FK.
        leg: (hip, knee, ankle, toe) indices.
        target: ankle targets (..., 3), metres.

    Returns:
        A copy of ``rot`` with the hip, knee and ankle rotations of ``leg`` changed; the
        ankle keeps its world orientation. Unreachable targets are approached along the
        hip-target line as far as the leg reaches.
    """
    hip, knee, ankle, _ = leg
    h, k, a = joints[..., hip, :], joints[..., knee, :], joints[..., ankle, :]
    l1, l2 = (k - h).norm(dim=-1, keepdim=True), (a - k).norm(dim=-1, keepdim=True)
    to_t = target - h
    dist = to_t.norm(dim=-1, keepdim=True).clamp_min(1e-6)
    u = to_t / dist
    d = dist.clamp((l1 - l2).abs() + 1e-4, (l1 + l2) * _REACH)
    pole = (k - h) - ((k - h) * u).sum(-1, keepdim=True) * u
    forward = glob[..., hip, :, 2]  # the hip's local z (forward) in world coordinates
    pole = torch.where(pole.norm(dim=-1, keepdim=True) > 1e-5, pole, forward)
    pole = pole - (pole * u).sum(-1, keepdim=True) * u
    pole = pole / pole.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    along = (l1 ** 2 + d ** 2 - l2 ** 2) / (2 * d)
    up = (l1 ** 2 - along ** 2).clamp_min(0.0).sqrt()
    new_knee = h + along * u + up * pole
    new_ankle = h + d * u
    r1 = _rotation_between(k - h, new_knee - h)
    r2 = _rotation_between(torch.einsum("...ab,...b->...a", r1, a - k), new_ankle - new_knee)
    g_hip = r1 @ glob[..., hip, :, :]
    g_knee = r2 @ r1 @ glob[..., knee, :, :]
    out = rot.clone()
    parent = glob[..., skeleton.PARENTS[hip], :, :]
    out[..., hip, :, :] = parent.transpose(-1, -2) @ g_hip
    out[..., knee, :, :] = g_hip.transpose(-1, -2) @ g_knee
    out[..., ankle, :, :] = g_knee.transpose(-1, -2) @ glob[..., ankle, :, :]
    return out


def foot_lock(smpl_poses: np.ndarray, root_trans: np.ndarray, contact: np.ndarray,
              blend: int = BLEND_FRAMES, with_joints: bool = False, leash: float | None = HOLD_LEASH_M,
              ground: bool = False, steps: bool = False, fps: float = 30.0, beats: np.ndarray | None = None,
              floor: bool = False, release: float | None = None, turn_steps: bool = False,
              toe_contact: np.ndarray | None = None, exact: bool = False):
    """Hold planted feet (module docstring), and with ``steps`` place them where the dancer travels.

    Args:
        smpl_poses: (n, t, 72) axis-angle; root_trans: (n, t, 3) metres.
        contact: per-leg contact (n, t, 2) bool (see :func:`leg_contacts`), or a function of the input's
            world joints (n, t, 24, 3) that returns it (:func:`detect_contacts`), so that contacts found
            from the joints take no forward kinematics pass of their own.
        leash: metres; a held ankle is kept within this horizontal distance of its own position
            (None: held exactly, however far the body travels).
        ground: first stand the root on the feet in contact (:func:`ground_offset`, from the contacts of the
            input's joints), then find the contacts to lock again on the grounded joints; ``contact`` must
            then be a function.
        floor: no foot joint ends under the floor (y = 0): a leg whose ankle or toe would sink is
            solved up onto it (the foot keeps its orientation).
        steps: wherever a dancer travels, its feet step along the path instead of being held
            (:func:`troupe.generate.stepping.plan_steps`: footfalls on ``beats``, frames as floats, at
            ``fps``), so travel never reads as gliding; with ``turn_steps`` also wherever it turns (its feet
            planted round it at its new heading, :data:`troupe.generate.stepping.TURN_SPEED_DEG`).
        release: metres; a leg whose ankle is more than this above its floor (after ``ground``) is not
            held, whatever ``contact`` says (:data:`RELEASE_LIFT_M` for contacts found in generated motion;
            None: every contact is held).
        toe_contact: (n, t, 2) bool per leg, where its toe is planted (None: the ankle is held). Where it is,
            the toe is held instead of the ankle: the whole foot moves by the toe's correction (the ankle keeps
            its world orientation), so a planted toe stays exactly where it was put down, heel lifting or not,
            and with ``floor`` it stands on the floor (y = 0), as the data's planted toes do.
        exact: solve in float64, as the data's own IK plants its feet (in float32 a held toe wanders by
            a few tenths of a micrometre, which a classifier of the data's windows tells apart), and return
            the joints as the forward kinematics of the float32 poses and root returned.
        with_joints: also return the world joints (n, t, 24, 3) of the result, from the one forward
            kinematics pass this runs (the pelvis drop moves every joint by the same amount, and
            only the solved legs' knees, ankles and toes are recomputed).

    Returns:
        (smpl_poses, root_trans) float32 copies with the locked legs solved (and the joints).
    """
    work = np.float64 if exact else np.float32
    poses = np.asarray(smpl_poses, work)
    root = np.array(root_trans, work)
    n, t = poses.shape[:2]
    rot = skeleton.axis_angle_to_matrix(torch.from_numpy(poses).reshape(n, t, skeleton.NUM_JOINTS, 3))
    with torch.no_grad():
        joints, glob = skeleton.forward_kinematics(rot, torch.from_numpy(root), return_global=True)
    if ground:
        offset = ground_offset(joints.numpy(), contact(joints.numpy()))
        root[..., 1] += offset
        joints[..., 1] += torch.from_numpy(offset.astype(work))[..., None]  # a raised root raises every joint alike
    if callable(contact):
        contact = contact(joints.numpy())
    ankle_idx = [leg[2] for leg in LEGS]
    ankles = joints[..., ankle_idx, :].numpy()  # (n, t, 2, 3)
    contact = np.asarray(contact, bool)
    toe_held = np.zeros_like(contact) if toe_contact is None else contact & np.asarray(toe_contact, bool)
    ankle_held = contact & ~toe_held
    if release is not None:  # each held point's own height: a planted toe under a raised heel is held
        ankle_held &= ~lifted(ankles[..., 1], release)
    target, weight = _held(ankles, ankle_held, blend, leash)
    if toe_held.any():  # the toe's correction moves the whole foot
        toes = joints[..., [leg[3] for leg in LEGS], :].numpy()
        if release is not None:
            toe_held &= ~lifted(toes[..., 1], release)
        toe_held = with_touchdown(toe_held)
        toe_target, toe_weight = _held(toes, toe_held, blend, leash, 0.0 if floor else None)
        w = toe_weight[..., None]
        target = ankles + w * (toe_target - toes) + (1.0 - w) * (target - ankles)
        weight = np.maximum(weight, toe_weight)
    if steps:
        target, weight = _with_steps(target, weight, joints.numpy(), rot[..., 0, :, :].numpy(), root, fps, beats,
                                     turn_steps)
    rest = skeleton.REST_OFFSETS
    reach = np.array([np.linalg.norm(rest[k]) + np.linalg.norm(rest[a]) for _, k, a, _ in LEGS])
    drop = _reach_drop(joints[..., [leg[0] for leg in LEGS], :].numpy(), target, weight, reach)
    if floor:  # no foot joint under the floor, wherever the leg is: those legs are solved up onto it
        target, weight = _above_floor(target, weight, joints.numpy(), drop)
    if not weight.any():
        return _result(poses, root, joints, with_joints, exact)
    root[..., 1] -= drop
    out = poses.reshape(n, t, skeleton.NUM_JOINTS, 3).copy()
    with torch.no_grad():
        joints[..., 1] -= torch.from_numpy(drop.astype(work))[..., None]  # a lower pelvis lowers every joint alike
        off = torch.as_tensor(rest, dtype=rot.dtype)
        for i, leg in enumerate(LEGS):
            on = weight[..., i] > 0
            if not on.any():
                continue
            hip, knee, ankle, toe = leg
            g_on, j = glob[on], joints[on]  # copies: j is updated below and written back
            new = two_bone_ik(rot[on], g_on, j, leg, torch.from_numpy(target[..., i, :][on].astype(work)))
            # the leg's forward kinematics again, as skeleton.forward_kinematics runs it
            g_hip = g_on[..., skeleton.PARENTS[hip], :, :] @ new[..., hip, :, :]
            g_knee = g_hip @ new[..., knee, :, :]
            j[..., knee, :] = j[..., hip, :] + torch.einsum("...ab,b->...a", g_hip, off[knee])
            j[..., ankle, :] = j[..., knee, :] + torch.einsum("...ab,b->...a", g_knee, off[ankle])
            j[..., toe, :] = j[..., ankle, :] + torch.einsum("...ab,b->...a", g_knee @ new[..., ankle, :, :], off[toe])
            joints[torch.from_numpy(on)] = j
            aa = skeleton.matrix_to_axis_angle(new[..., [hip, knee, ankle], :, :]).numpy()  # (k, 3, 3)
            for col, jt in enumerate((hip, knee, ankle)):  # only the solved joints change, bit for bit elsewhere
                out[..., jt, :][on] = aa[:, col]
    return _result(out.reshape(n, t, -1), root, joints, with_joints, exact)


def _result(poses: np.ndarray, root: np.ndarray, joints: torch.Tensor, with_joints: bool, exact: bool) -> tuple:
    """:func:`foot_lock`'s return: poses (n, t, 72) and root (n, t, 3) as float32, and with ``with_joints``
    the joints (n, t, 24, 3) float32: with ``exact`` the forward kinematics of those float32 values, as a
    reader of the file finds them, else ``joints`` as solved."""
    result = (poses.astype(np.float32), root.astype(np.float32))
    if not with_joints:
        return result
    return result + (skeleton.smpl_to_joints(*result) if exact else joints.numpy().astype(np.float32),)


def _held(points: np.ndarray, contact: np.ndarray, blend: int, leash: float | None,
          height: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Targets (n, t, 2, 3) m and weights (n, t, 2) that hold one foot point per leg, ``points``
    (n, t, 2, 3) world positions, through its ``contact`` (n, t, 2) stretches (:func:`lock_targets`, at
    ``height``), each within ``leash`` (m) of the point's own position."""
    n, t = contact.shape[:2]
    flat_t, flat_w = lock_targets(points.transpose(0, 2, 1, 3).reshape(n * 2, t, 3),
                                  contact.transpose(0, 2, 1).reshape(n * 2, t), blend, height=height)
    held = flat_t.reshape(n, 2, t, 3).transpose(0, 2, 1, 3)
    weight = flat_w.reshape(n, 2, t).transpose(0, 2, 1)
    return points + weight[..., None] * leashed(held - points, leash), weight


def _above_floor(target: np.ndarray, weight: np.ndarray, joints: np.ndarray,
                 drop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ankle targets (n, t, 2, 3) and weights (n, t, 2) raised so that no leg's lowest foot joint
    (ankle or toe) ends below the floor (y = 0): a leg already solved keeps its target, raised
    where needed; a free leg whose joint would sink (after the pelvis ``drop`` (n, t)) is solved to
    its own ankle raised by as much. The IK keeps the foot's orientation, so the toe moves with
    the ankle. ``joints`` (n, t, 24, 3) before the drop."""
    ankles = joints[:, :, [leg[2] for leg in LEGS]].copy()  # (n, t, 2, 3), lowered with the pelvis
    ankles[..., 1] -= drop[..., None]
    # how far each leg's lowest joint lies below its ankle (the toe's drop, 0 when the toe is higher)
    under = np.maximum(joints[:, :, [leg[2] for leg in LEGS], 1] - joints[:, :, [leg[3] for leg in LEGS], 1], 0.0)
    where = np.where((weight > 0)[..., None], target, ankles)
    lift = np.maximum(under - where[..., 1], 0.0)  # how far the lowest joint is under the floor
    sink = lift > 0
    if not sink.any():
        return target, weight
    where = where.copy()
    where[..., 1] += lift
    return where.astype(target.dtype), np.where(sink, np.maximum(weight, 1.0), weight).astype(np.float32)


def _with_steps(target: np.ndarray, weight: np.ndarray, joints: np.ndarray, root_rot: np.ndarray,
                root: np.ndarray, fps: float, beats: np.ndarray | None,
                turns: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The lock's ankle targets (n, t, 2, 3) and weights (n, t, 2) with every travel stepped
    (:func:`troupe.generate.stepping.plan_steps`; ``joints`` (n, t, 24, 3) the dance's); a stepped frame takes
    the step's target."""
    from troupe.generate import stepping

    target, weight = target.copy(), weight.copy()
    ankles = joints[:, :, [leg[2] for leg in LEGS]]
    toes = joints[:, :, [leg[3] for leg in LEGS], 1]
    lift = np.maximum(ankles[..., 1] - toes, 0.0)  # (n, t, 2): the ankle over the leg's lowest joint
    for i in range(len(root)):
        step_t, step_w = stepping.plan_steps(root[i], root_rot[i], ankles[i], lift[i], fps, beats, turns)
        if not step_w.any():
            continue
        w = step_w[..., None]
        target[i] = target[i] * (1 - w) + step_t * w
        weight[i] = np.maximum(weight[i], step_w)
    return target, weight


def ground_offset(joints: np.ndarray, contact: np.ndarray, smooth_frames: float = 1.5) -> np.ndarray:
    """How far (n, t) m to raise each dancer's root so that the lowest foot joint of a leg in contact
    stands on the floor (y = 0), as the data's pelvis stands on its planted feet.

    ``joints`` (n, t, 24, 3) and ``contact`` (n, t, 2) per leg (:func:`detect_contacts`). Where no
    leg is in contact (a jump), the offset is interpolated between the neighbouring contacts, so a
    flight keeps its own arc; the offset is smoothed over ``smooth_frames`` (Gaussian sigma). The
    root and every joint move by it alike, so no forward kinematics is needed after.
    """
    n, t = joints.shape[:2]
    out = np.zeros((n, t), np.float32)
    frames = np.arange(t)
    for i in range(n):
        lows = np.stack([joints[i, :, [a, f], 1].min(0) for _, _, a, f in LEGS], axis=-1)  # (t, 2)
        lows = np.where(contact[i], lows, np.inf).min(-1)
        down = np.isfinite(lows)
        if down.any():
            out[i] = gaussian_filter1d(np.interp(frames, frames[down], -lows[down]), smooth_frames, mode="nearest")
    return out


def ground(joints: np.ndarray, root_trans: np.ndarray, contact: np.ndarray, smooth_frames: float = 1.5) -> np.ndarray:
    """The root (n, t, 3) raised or lowered by :func:`ground_offset`."""
    out = np.array(root_trans, dtype=np.float32, copy=True)
    out[..., 1] += ground_offset(joints, contact, smooth_frames)
    return out
