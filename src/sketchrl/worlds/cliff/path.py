"""The cliff world's path geometry, rewards and features, as numba kernels over copies.

A copy's path is a polyline ``points[i, 0 .. n]`` (n = its sketch length)
from the origin, one straight segment per sketch symbol:
``points[k + 1] = points[k] + lengths[k] * dirs[k]``. The arc length of a
point is that of its projection on the nearest segment (the first one on
ties); ``cum[k]`` is the arc length where segment k starts. The features use it.

The progress shaping uses a *continuous* arc length instead (:func:`_progress`):
the nearest-segment one jumps by up to twice the lateral offset where the torso
crosses a corner's inner diagonal. With ``phi_k(p) = cum[k] + (p - points[k]) . dirs[k]``
(segment k's arc length, unclamped), corner k (between segments k and k + 1, at
``c = points[k + 1]``) blends ``phi_k`` into ``phi_{k+1}`` over a band of
``blend`` metres either side of the corner along the centre line::

    progress(p) = clamp(phi_0(p) + sum_k lam_k(p) (phi_{k+1}(p) - phi_k(p)), 0, total)
    lam_k(p)    = clamp((mu_k(p) + blend) / (2 blend), 0, 1)
    mu_k(p)     = (p - c) . (dirs[k] + dirs[k+1]) / (1 + dirs[k] . dirs[k+1])

``mu_k`` is the signed centre-line distance from the corner on both segments;
``phi_{k+1} - phi_k = (p - c) . (dirs[k+1] - dirs[k])``. It is a function of the
torso's position (so the progress of an episode telescopes exactly), equals the
arc length outside the bands (the centre line inside them is walked at 0.5 ..
1.5 m per metre, 2 * blend in all), and is Lipschitz: with 90 degree corners and
blend = path_width / 2 at most 1 + 3 / sqrt(2) (3.1) m per metre of torso motion
on the path (measured 2.75; the nearest-segment arc length: 165).
Assumes each corner's bisector half-plane separates the path before it from
the path after it (true for the world file's tasks: no U-turns, at most two
corners); the world passes ``blend = min(path_width, segment_min) / 2``.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from sketchrl import rng


@nb.njit(cache=True)
def draw_episodes(mask, tasks, states, task_dirs, task_lengths, seg_min, seg_max, noise,
                  points, dirs, lengths, cum, nseg, qpos_noise, qvel_noise, start_speed=0.0):
    """Draw the paths and initial-state noise of the copies in ``mask``.

    Draw order per copy: the segment lengths, then the qpos noise
    U(-noise, noise), then the qvel noise noise * N(0, 1); with
    ``start_speed > 0`` then a push added to the torso's horizontal velocity:
    speed U(0, start_speed), heading the first segment's direction turned by
    U(-90, 90) degrees (no draws when 0, so the default streams are unchanged).
    """
    for i in range(mask.shape[0]):
        if not mask[i]:
            continue
        t = tasks[i]
        n = task_lengths[t]
        nseg[i] = n
        points[i, 0, 0] = 0.0
        points[i, 0, 1] = 0.0
        cum[i, 0] = 0.0
        for k in range(dirs.shape[1]):
            if k < n:
                length = seg_min + (seg_max - seg_min) * rng.next_float(states, i)
                dirs[i, k, 0] = task_dirs[t, k, 0]
                dirs[i, k, 1] = task_dirs[t, k, 1]
            else:
                length = 0.0
                dirs[i, k, 0] = 0.0
                dirs[i, k, 1] = 0.0
            lengths[i, k] = length
            points[i, k + 1, 0] = points[i, k, 0] + length * dirs[i, k, 0]
            points[i, k + 1, 1] = points[i, k, 1] + length * dirs[i, k, 1]
            cum[i, k + 1] = cum[i, k] + length
        for j in range(qpos_noise.shape[1]):
            qpos_noise[i, j] = noise * (2.0 * rng.next_float(states, i) - 1.0)
        for j in range(qvel_noise.shape[1]):
            qvel_noise[i, j] = noise * rng.next_normal(states, i)
        if start_speed > 0.0:
            speed = start_speed * rng.next_float(states, i)
            turn = (rng.next_float(states, i) - 0.5) * np.pi
            cos_t, sin_t = np.cos(turn), np.sin(turn)
            qvel_noise[i, 0] += speed * (cos_t * dirs[i, 0, 0] - sin_t * dirs[i, 0, 1])
            qvel_noise[i, 1] += speed * (sin_t * dirs[i, 0, 0] + cos_t * dirs[i, 0, 1])


@nb.njit(cache=True, inline="always")
def _on_segment(px, py, points, dirs, lengths, k, i):
    """Segment k's clamped along-distance of the point, its squared distance from it, its signed lateral offset."""
    dx = dirs[i, k, 0]
    dy = dirs[i, k, 1]
    rx = px - points[i, k, 0]
    ry = py - points[i, k, 1]
    along = rx * dx + ry * dy
    if along < 0.0:
        along = 0.0
    elif along > lengths[i, k]:
        along = lengths[i, k]
    ex = rx - along * dx
    ey = ry - along * dy
    return along, ex * ex + ey * ey, dx * ry - dy * rx


@nb.njit(cache=True, inline="always")
def _project(px, py, points, dirs, lengths, cum, n, i):
    """(arc length, segment, signed lateral offset, left of the direction positive)."""
    best = np.inf
    best_s = 0.0
    best_k = 0
    best_lat = 0.0
    for k in range(n):
        along, d2, lat = _on_segment(px, py, points, dirs, lengths, k, i)
        if d2 < best:
            best = d2
            best_s = cum[i, k] + along
            best_k = k
            best_lat = lat
    return best_s, best_k, best_lat


@nb.njit(cache=True, inline="always")
def _progress(px, py, points, dirs, cum, n, i, blend):
    """Continuous arc length of the point (px, py) on copy i's path (module docstring)."""
    s = (px - points[i, 0, 0]) * dirs[i, 0, 0] + (py - points[i, 0, 1]) * dirs[i, 0, 1]
    for k in range(n - 1):
        ax = dirs[i, k, 0]
        ay = dirs[i, k, 1]
        bx = dirs[i, k + 1, 0]
        by = dirs[i, k + 1, 1]
        rx = px - points[i, k + 1, 0]
        ry = py - points[i, k + 1, 1]
        diff = rx * (bx - ax) + ry * (by - ay)
        if diff == 0.0:
            continue  # straight on (or exactly on the corner)
        denom = 1.0 + ax * bx + ay * by
        if denom < 1e-9:
            denom = 1e-9  # a U-turn: not supported, see the module docstring
        mu = (rx * (ax + bx) + ry * (ay + by)) / denom
        lam = (mu + blend) / (2.0 * blend)
        if lam < 0.0:
            lam = 0.0
        elif lam > 1.0:
            lam = 1.0
        s += lam * diff
    total = cum[i, n]
    if s < 0.0:
        return 0.0
    if s > total:
        return total
    return s


@nb.njit(cache=True)
def project_rows(rows, qpos, points, dirs, lengths, cum, nseg, s_out, blend):
    """Continuous arc length (:func:`_progress`) of the torso of each copy in ``rows`` into ``s_out[row]``."""
    for j in range(rows.shape[0]):
        i = rows[j]
        s_out[i] = _progress(qpos[i, 0], qpos[i, 1], points, dirs, cum, nseg[i], i, blend)


@nb.njit(cache=True, inline="always")
def _fallen(qpos, i, top, fall_height):
    qx = qpos[i, 4]
    qy = qpos[i, 5]
    up_z = 1.0 - 2.0 * (qx * qx + qy * qy)
    return qpos[i, 2] < top + fall_height or up_z < 0.0


@nb.njit(cache=True, inline="always")
def _on_goal(qpos, i, points, nseg, half_width):
    n = nseg[i]
    return (abs(qpos[i, 0] - points[i, n, 0]) <= half_width
            and abs(qpos[i, 1] - points[i, n, 1]) <= half_width)


@nb.njit(cache=True)
def step_rewards(acting, qpos, control, points, dirs, lengths, cum, nseg, steps, s, top, fall_height,
                 progress_weight, control_weight, alive_weight, fall_penalty,
                 parts, reward, terminated, blend, goal_step_reward, half_width):
    """Rewards after the physics step of the copies in ``acting``.

    ``parts[i]`` = (progress, control, alive, fall); ``s`` (continuous arc
    lengths, :func:`_progress`) is updated. ``steps[i] >= 0`` (``[cliff] progress_cap =
    "segment"``): ``s`` counts at most to the end of segment ``min(steps[i], n - 1)``, so
    progress beyond it is paid once the pointer moves on; ``steps[i] < 0``: the whole
    path. Copies not acting get zeros. The
    alive part is ``alive_weight`` while up, ``goal_step_reward`` instead while
    the torso is over the goal tile (the STOP trap, docs/cliff.md).
    """
    for i in range(acting.shape[0]):
        if not acting[i]:
            for p in range(parts.shape[1]):
                parts[i, p] = 0.0
            reward[i] = 0.0
            terminated[i] = False
            continue
        s_new = _progress(qpos[i, 0], qpos[i, 1], points, dirs, cum, nseg[i], i, blend)
        if steps[i] >= 0:
            s_new = min(s_new, cum[i, min(steps[i], nseg[i] - 1) + 1])
        progress = progress_weight * (s_new - s[i])
        s[i] = s_new
        sq = 0.0
        for a in range(control.shape[1]):
            sq += control[i, a] * control[i, a]
        fell = _fallen(qpos, i, top, fall_height)
        parts[i, 0] = progress
        parts[i, 1] = -control_weight * sq
        if fell:
            parts[i, 2] = 0.0
        elif _on_goal(qpos, i, points, nseg, half_width):
            parts[i, 2] = goal_step_reward
        else:
            parts[i, 2] = alive_weight
        parts[i, 3] = fall_penalty if fell else 0.0
        reward[i] = parts[i, 0] + parts[i, 1] + parts[i, 2] + parts[i, 3]
        terminated[i] = fell


@nb.njit(cache=True)
def goal_flags(qpos, qvel, points, nseg, half_width, top, fall_height, max_speed, out):
    """Whether each copy's torso is over its goal tile, has not fallen and moves at most ``max_speed`` (m/s,
    horizontally; ``inf``: any speed)."""
    for i in range(out.shape[0]):
        slow = qvel[i, 0] * qvel[i, 0] + qvel[i, 1] * qvel[i, 1] <= max_speed * max_speed
        out[i] = _on_goal(qpos, i, points, nseg, half_width) and not _fallen(qpos, i, top, fall_height) and slow


@nb.njit(cache=True, inline="always")
def _write_proprio(qpos, qvel, i, top, out, j):
    """Copy i's proprioceptive features into ``out[j, :proprio_size]`` (both feature sets start with them).

    Returns ``(proprio_size, cos, sin)`` of the heading (the torso's x axis on the floor).
    """
    qw = qpos[i, 3]
    qx = qpos[i, 4]
    qy = qpos[i, 5]
    qz = qpos[i, 6]
    # torso x axis (heading) and z axis (up) in the world frame
    hx = 1.0 - 2.0 * (qy * qy + qz * qz)
    hy = 2.0 * (qx * qy + qw * qz)
    norm = np.sqrt(hx * hx + hy * hy)
    if norm < 1e-9:
        c, sn = 1.0, 0.0
    else:
        c, sn = hx / norm, hy / norm
    out[j, 0] = qpos[i, 2] - top
    out[j, 1] = 2.0 * (qx * qz + qw * qy)
    out[j, 2] = 2.0 * (qy * qz - qw * qx)
    out[j, 3] = 1.0 - 2.0 * (qx * qx + qy * qy)
    out[j, 4] = c
    out[j, 5] = sn
    f = 6
    nj = qpos.shape[1] - 7
    for a in range(nj):
        out[j, f + a] = qpos[i, 7 + a]
    f += nj
    for a in range(qvel.shape[1] - 6):
        out[j, f + a] = qvel[i, 6 + a]
    f += qvel.shape[1] - 6
    # linear velocity in the heading frame, angular velocity (torso frame)
    vx = qvel[i, 0]
    vy = qvel[i, 1]
    out[j, f] = c * vx + sn * vy
    out[j, f + 1] = -sn * vx + c * vy
    out[j, f + 2] = qvel[i, 2]
    out[j, f + 3] = qvel[i, 3]
    out[j, f + 4] = qvel[i, 4]
    out[j, f + 5] = qvel[i, 5]
    return f + 6, c, sn


@nb.njit(cache=True, inline="always")
def _clip_row(out, j, width, clip):
    """Clip ``out[j, :width]`` to [-clip, clip]."""
    for a in range(width):
        v = out[j, a]
        if v > clip:
            out[j, a] = clip
        elif v < -clip:
            out[j, a] = -clip


@nb.njit(cache=True, inline="always")
def _project_on(px, py, points, dirs, lengths, cum, k, i):
    """(arc length, segment, signed lateral offset) of the projection on segment ``k`` alone."""
    along, _, lat = _on_segment(px, py, points, dirs, lengths, k, i)
    return cum[i, k] + along, k, lat


@nb.njit(cache=True)
def write_features(rows, qpos, qvel, points, dirs, lengths, cum, nseg, top, half_width,
                   num_look, spacing, clip, out, steps):
    """Features of the copies ``rows`` into ``out`` (len(rows), F); layout in docs/cliff.md.

    ``steps[i] >= 0`` (the ``segment`` set): the path features describe segment
    ``min(steps[i], n - 1)`` as if the path ended there -- the projection on it,
    no next segment, the metres to its end as the metres to the goal, the
    lookahead clamped at its end, the flag on its end square. On a one-segment
    path that is exactly the ``path`` set. ``steps[i] < 0``: the ``path`` set
    (the nearest segment, the whole path).
    """
    for j in range(rows.shape[0]):
        i = rows[j]
        f, c, sn = _write_proprio(qpos, qvel, i, top, out, j)
        n = nseg[i]
        px = qpos[i, 0]
        py = qpos[i, 1]
        if steps[i] >= 0:
            s, k, lat = _project_on(px, py, points, dirs, lengths, cum, min(steps[i], n - 1), i)
            # the path ends, for these features, at the end of segment k; showing the next segment
            # and the metres to the real goal here breaks the one-segment STOP (docs/cliff.md)
            end = k + 1
        else:
            s, k, lat = _project(px, py, points, dirs, lengths, cum, n, i)
            end = n
        dx = dirs[i, k, 0]
        dy = dirs[i, k, 1]
        out[j, f] = c * dx + sn * dy
        out[j, f + 1] = -sn * dx + c * dy
        if k + 1 < end:
            nx = dirs[i, k + 1, 0]
            ny = dirs[i, k + 1, 1]
            out[j, f + 2] = c * nx + sn * ny
            out[j, f + 3] = -sn * nx + c * ny
        else:
            out[j, f + 2] = 0.0
            out[j, f + 3] = 0.0
        out[j, f + 4] = lat
        out[j, f + 5] = cum[i, k + 1] - s
        out[j, f + 6] = cum[i, end] - s
        f += 7
        # points on the centre line ahead, relative to the torso, heading frame
        for p in range(num_look):
            target = s + spacing * (p + 1)
            if target > cum[i, end]:
                target = cum[i, end]
            m = 0
            while m + 1 < end and target > cum[i, m + 1]:
                m += 1
            along = target - cum[i, m]
            gx = points[i, m, 0] + along * dirs[i, m, 0] - px
            gy = points[i, m, 1] + along * dirs[i, m, 1] - py
            out[j, f] = c * gx + sn * gy
            out[j, f + 1] = -sn * gx + c * gy
            f += 2
        on_end = (abs(qpos[i, 0] - points[i, end, 0]) <= half_width
                  and abs(qpos[i, 1] - points[i, end, 1]) <= half_width)
        out[j, f] = 1.0 if on_end else 0.0
        _clip_row(out, j, f + 1, clip)


def feature_size(nq: int, nv: int, num_look: int) -> int:
    """Length of a feature row (see :func:`write_features`)."""
    return proprio_size(nq, nv) + 7 + 2 * num_look + 1


def proprio_size(nq: int, nv: int) -> int:
    """Length of the proprioceptive head of a feature row, shared by both feature sets."""
    return 6 + (nq - 7) + (nv - 6) + 6


@nb.njit(cache=True, inline="always")
def _box_interval(ox, oy, ux, uy, cx, cy, ax, ay, half_len, half_wid):
    """Ray ``o + t u`` against the rectangle centred at ``c`` with long axis ``a``: (t_in, t_out).

    Slab method in the rectangle's frame; an empty interval has t_in > t_out.
    """
    rx = ox - cx
    ry = oy - cy
    t_in = -1e30
    t_out = 1e30
    for axis in range(2):
        if axis == 0:
            o = rx * ax + ry * ay
            u = ux * ax + uy * ay
            h = half_len
        else:
            o = -rx * ay + ry * ax
            u = -ux * ay + uy * ax
            h = half_wid
        if abs(u) < 1e-12:
            if abs(o) > h:
                return 1.0, -1.0
        else:
            t1 = (-h - o) / u
            t2 = (h - o) / u
            if t1 > t2:
                t1, t2 = t2, t1
            if t1 > t_in:
                t_in = t1
            if t2 < t_out:
                t_out = t2
    return t_in, t_out


@nb.njit(cache=True)
def write_terrain_features(rows, qpos, qvel, points, dirs, lengths, nseg, top, half_width,
                           ray_dirs, ray_range, clip, out):
    """Features of the ``terrain`` set: proprioception, then the path as rays in the world frame.

    Ray r starts at the torso's floor position and points along ``ray_dirs[r]``
    (compass, world frame); its feature is the distance it runs on the path's
    top surface (the union of the segment boxes, each reaching ``half_width``
    past both ends) before it leaves it, capped at ``ray_range``; 0 off the path.
    Nothing in this set names the goal or the next segment, so the end of a
    segment at a corner looks like the end of a path to the subpolicy walking it.
    """
    nr = ray_dirs.shape[0]
    for j in range(rows.shape[0]):
        i = rows[j]
        f = _write_proprio(qpos, qvel, i, top, out, j)[0]
        n = nseg[i]
        px = qpos[i, 0]
        py = qpos[i, 1]
        for r in range(nr):
            ux = ray_dirs[r, 0]
            uy = ray_dirs[r, 1]
            reach = 0.0
            # grow the reach through every box the ray is inside of at the current reach
            for _ in range(n):
                grown = False
                for k in range(n):
                    cx = 0.5 * (points[i, k, 0] + points[i, k + 1, 0])
                    cy = 0.5 * (points[i, k, 1] + points[i, k + 1, 1])
                    t_in, t_out = _box_interval(px, py, ux, uy, cx, cy, dirs[i, k, 0], dirs[i, k, 1],
                                                0.5 * lengths[i, k] + half_width, half_width)
                    if t_in <= reach + 1e-9 and t_out > reach:
                        reach = t_out
                        grown = True
                if not grown:
                    break
            if reach > ray_range:
                reach = ray_range
            out[j, f + r] = reach
        _clip_row(out, j, f + nr, clip)
