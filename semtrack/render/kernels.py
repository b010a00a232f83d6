"""The renderer's compiled passes (numba).

1. ``column_pass``: for each entry of the view's azimuth table (one per image column for a
   level camera), identify the obstacle edge the project's caster hit (its normal, texture
   coordinate, opening), the nearest open-doorway lintel in front of it and the furniture boxes
   in front of it, sorted by distance.
2. ``pixel_pass``: for each pixel, its ray in the level frame (pitch and roll applied), the
   azimuth entry it falls in and the tangent of its elevation; the nearest of floor, ceiling,
   wall, lintel and furniture along it (2.5-D: every surface is vertical or horizontal); then
   texture, lighting (ambient, ceiling lights, window light, sun patches, contact darkening)
   into linear radiance, Euclidean depth and a pixel class.
3. ``tone_pass``: exposure, white balance, vignetting, read and shot noise (a counter-based
   hash, so the same seed gives the same bytes), sRGB gamma, 8 bits.
"""

from __future__ import annotations

import math

import numba
import numpy as np

MAXF = 8  # furniture boxes kept per column (nearest first)
PIX_WALL, PIX_WINDOW, PIX_DOOR, PIX_NONE, PIX_FLOOR, PIX_CEILING, PIX_FURNITURE = 0, 1, 2, 3, 4, 5, 6
PIXEL_CLASSES = ("wall", "window", "door", "none", "floor", "ceiling", "furniture")

_WALL, _WINDOW, _DOOR, _UNKNOWN = 0, 1, 2, 3


@numba.njit(cache=True, fastmath=True, error_model="numpy")
def column_pass(
    ox: float,
    oy: float,
    ang: np.ndarray,
    depth: np.ndarray,
    edges: np.ndarray,
    edge_cls: np.ndarray,
    edge_info: np.ndarray,
    doorways: np.ndarray,
    boxes: np.ndarray,
    box_ids: np.ndarray,
    surf: np.ndarray,
    nrm: np.ndarray,
    along: np.ndarray,
    op_idx: np.ndarray,
    op_s: np.ndarray,
    jamb: np.ndarray,
    t_lint: np.ndarray,
    nf: np.ndarray,
    f_tin: np.ndarray,
    f_tout: np.ndarray,
    f_box: np.ndarray,
    f_nrm: np.ndarray,
) -> None:
    K = ang.shape[0]
    E = edges.shape[0]
    for k in range(K):
        dx, dy = math.cos(ang[k]), math.sin(ang[k])
        D = depth[k]
        px, py = ox + D * dx, oy + D * dy
        best, be = 1e30, -1
        for e in range(E):
            x0, y0, x1, y1 = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]
            vx, vy = x1 - x0, y1 - y0
            l2 = vx * vx + vy * vy
            t = ((px - x0) * vx + (py - y0) * vy) / l2 if l2 > 0 else 0.0
            t = min(1.0, max(0.0, t))
            qx, qy = x0 + t * vx - px, y0 + t * vy - py
            d2 = qx * qx + qy * qy
            if d2 < best - 1e-18 or (d2 <= best + 1e-18 and be >= 0 and edge_cls[e] < edge_cls[be]):
                best, be = d2, e
        if be < 0 or best > 1e-6:
            surf[k] = _UNKNOWN
            nrm[k, 0], nrm[k, 1] = -dx, -dy
            along[k] = 0.0
            op_idx[k] = -1
            op_s[k] = 0.0
            jamb[k] = 0
        else:
            nx, ny = edge_info[be, 0], edge_info[be, 1]
            along[k] = px * ny - py * nx  # coordinate along the edge's direction (-ny, nx) up to sign
            if nx * dx + ny * dy > 0:
                nx, ny = -nx, -ny
            nrm[k, 0], nrm[k, 1] = nx, ny
            surf[k] = edge_cls[be]
            o = int(edge_info[be, 2])
            op_idx[k] = o
            op_s[k] = 0.0
            jamb[k] = int(edge_info[be, 3])
        # lintels of open doorways in front of the hit
        tl = 1e30
        for j in range(doorways.shape[0]):
            ax, ay, ux, uy = doorways[j, 0], doorways[j, 1], doorways[j, 2], doorways[j, 3]
            wx, wy, w, h = doorways[j, 4], doorways[j, 5], doorways[j, 6], doorways[j, 7]
            for side in (-1.0, 1.0):
                sx, sy = ax + side * h * wx, ay + side * h * wy
                den = dx * uy - dy * ux
                if abs(den) < 1e-12:
                    continue
                qx, qy = sx - ox, sy - oy
                t = (qx * uy - qy * ux) / den
                s = (qx * dy - qy * dx) / den
                if t > 1e-6 and t < D and s >= 0.0 and s <= w and t < tl:
                    tl = t
        t_lint[k] = tl
        # furniture in front of the wall, nearest first
        n = 0
        for bi in range(box_ids.shape[0]):
            b = box_ids[bi]
            cx, cy, ux, uy, hx, hy = boxes[b, 0], boxes[b, 1], boxes[b, 2], boxes[b, 3], boxes[b, 4], boxes[b, 5]
            rx, ry = ox - cx, oy - cy
            lx, ly = rx * ux + ry * uy, -rx * uy + ry * ux
            ldx, ldy = dx * ux + dy * uy, -dx * uy + dy * ux
            tmin, tmax, axis = -1e30, 1e30, 0
            ok = True
            if abs(ldx) < 1e-12:
                if abs(lx) > hx:
                    ok = False
            else:
                t1, t2 = (-hx - lx) / ldx, (hx - lx) / ldx
                if t1 > t2:
                    t1, t2 = t2, t1
                if t1 > tmin:
                    tmin, axis = t1, 0
                tmax = min(tmax, t2)
            if ok:
                if abs(ldy) < 1e-12:
                    if abs(ly) > hy:
                        ok = False
                else:
                    t1, t2 = (-hy - ly) / ldy, (hy - ly) / ldy
                    if t1 > t2:
                        t1, t2 = t2, t1
                    if t1 > tmin:
                        tmin, axis = t1, 1
                    tmax = min(tmax, t2)
            if not ok or tmax <= max(tmin, 0.0) or tmin >= D:
                continue
            if tmin < 0.0:
                tmin = 0.0
            if axis == 0:
                sg = -1.0 if ldx > 0 else 1.0
                fnx, fny = sg * ux, sg * uy
            else:
                sg = -1.0 if ldy > 0 else 1.0
                fnx, fny = -sg * uy, sg * ux
            # insertion into the sorted list
            pos = n
            while pos > 0 and f_tin[k, pos - 1] > tmin:
                pos -= 1
            if pos >= MAXF:
                continue
            last = min(n, MAXF - 1)
            for q in range(last, pos, -1):
                f_tin[k, q] = f_tin[k, q - 1]
                f_tout[k, q] = f_tout[k, q - 1]
                f_box[k, q] = f_box[k, q - 1]
                f_nrm[k, q, 0] = f_nrm[k, q - 1, 0]
                f_nrm[k, q, 1] = f_nrm[k, q - 1, 1]
            f_tin[k, pos], f_tout[k, pos], f_box[k, pos] = tmin, min(tmax, D), b
            f_nrm[k, pos, 0], f_nrm[k, pos, 1] = fnx, fny
            if n < MAXF:
                n += 1
        nf[k] = n


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _tex(textures: np.ndarray, scale: np.ndarray, t: int, u: float, v: float) -> tuple[float, float, float]:
    S = textures.shape[1]
    sc = scale[t]
    iu = int(math.floor(u * sc)) % S
    iv = int(math.floor(v * sc)) % S
    return textures[t, iv, iu, 0], textures[t, iv, iu, 1], textures[t, iv, iu, 2]


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _room_of(room_map: np.ndarray, x0: float, y0: float, res: float, x: float, y: float, R: int) -> int:
    c = int(math.floor((x - x0) / res))
    r = int(math.floor((y - y0) / res))
    if r < 0 or c < 0 or r >= room_map.shape[0] or c >= room_map.shape[1]:
        return R
    v = room_map[r, c]
    return R if v < 0 else v


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _irradiance(
    px: float,
    py: float,
    pz: float,
    nx: float,
    ny: float,
    nz: float,
    room: int,
    lights: np.ndarray,
    light_start: np.ndarray,
    room_params: np.ndarray,
    lz_shift: float,
    amb: float,
) -> tuple[float, float, float]:
    er, eg, eb = room_params[room, 10] * amb, room_params[room, 11] * amb, room_params[room, 12] * amb
    for l in range(light_start[room], light_start[room + 1]):
        lx, ly, lz = lights[l, 0] - px, lights[l, 1] - py, lights[l, 2] - lz_shift - pz
        d2 = lx * lx + ly * ly + lz * lz + 1e-6
        inv = 1.0 / math.sqrt(d2)
        c = (nx * lx + ny * ly + nz * lz) * inv
        if c <= 0.0:
            continue
        w = c / (d2 + 0.4)
        if lights[l, 10] == 0.0:  # window light: emits into the room
            lobe = -(lights[l, 6] * lx + lights[l, 7] * ly) * inv
            if lobe <= 0.0:
                continue
            w *= 0.3 + lobe
        er += lights[l, 3] * w
        eg += lights[l, 4] * w
        eb += lights[l, 5] * w
    return er, eg, eb


@numba.njit(cache=True, fastmath=True, error_model="numpy")
def pixel_pass(
    cam: np.ndarray,
    rot: np.ndarray,
    fx: float,
    cx: float,
    cy: float,
    k0: float,
    dk: float,
    dirs: np.ndarray,
    depth: np.ndarray,
    surf: np.ndarray,
    nrm: np.ndarray,
    along: np.ndarray,
    op_idx: np.ndarray,
    t_lint: np.ndarray,
    jamb: np.ndarray,
    nf: np.ndarray,
    f_tin: np.ndarray,
    f_tout: np.ndarray,
    f_box: np.ndarray,
    f_nrm: np.ndarray,
    openings: np.ndarray,
    doorway_h: float,
    home: np.ndarray,
    room_params: np.ndarray,
    room_map: np.ndarray,
    rm_x0: float,
    rm_y0: float,
    rm_res: float,
    lights: np.ndarray,
    light_start: np.ndarray,
    textures: np.ndarray,
    tex_scale: np.ndarray,
    boxes: np.ndarray,
    box_look: np.ndarray,
    op_room: np.ndarray,
    out_lin: np.ndarray,
    out_depth: np.ndarray,
    out_cls: np.ndarray,
) -> None:
    """Fill out_lin (H, W, 3) linear radiance, out_depth (H, W) Euclidean metres and out_cls
    (H, W) pixel classes. ``cam`` = (x, y, height, ceiling); ``rot`` camera -> level frame."""
    H, W = out_cls.shape
    K = dirs.shape[0]
    R = room_params.shape[0] - 1
    ox, oy, h, ceil = cam[0], cam[1], cam[2], cam[3]
    door_h, sill, top, bb_h = home[1], home[2], home[3], home[4]
    sun_x, sun_y, sun_z, sun_i = home[17], home[18], home[19], home[20]
    fix_i = home[23]
    wall_room = np.empty(K, np.int64)
    for k in range(K):
        t = depth[k] - 0.05
        wall_room[k] = _room_of(room_map, rm_x0, rm_y0, rm_res, ox + t * dirs[k, 0], oy + t * dirs[k, 1], R)
    for v in range(H):
        yc = (v - cy) / fx
        for u in range(W):
            xc = (u - cx) / fx
            xl = rot[0, 0] * xc + rot[0, 1] * yc + rot[0, 2]
            yl = rot[1, 0] * xc + rot[1, 1] * yc + rot[1, 2]
            zl = rot[2, 0] * xc + rot[2, 1] * yc + rot[2, 2]
            if zl < 1e-6:
                zl = 1e-6
            xp = cx + fx * (xl / zl)
            k = int(math.floor((xp - k0) / dk + 0.5))
            if k < 0:
                k = 0
            elif k >= K:
                k = K - 1
            hn = math.sqrt(xl * xl + zl * zl)
            s = -yl / hn  # tangent of the elevation
            D = depth[k]
            t = D
            kind = 0  # 0 wall, 1 floor, 2 ceiling, 3 lintel, 4 furniture
            if s < -1e-12:
                tf = h / -s
                if tf < t:
                    t, kind = tf, 1
            elif s > 1e-12:
                tc = (ceil - h) / s
                if tc < t:
                    t, kind = tc, 2
            tl = t_lint[k]
            if tl < t and h + tl * s > door_h:
                t, kind = tl, 3
            fb, face = -1, 0
            fnx, fny = 0.0, 0.0
            for j in range(nf[k]):
                tin = f_tin[k, j]
                if tin >= t:
                    break
                b = f_box[k, j]
                z0, z1 = boxes[b, 6], boxes[b, 7]
                if abs(s) < 1e-12:
                    if h < z0 or h > z1:
                        continue
                    ta, tb = -1e30, 1e30
                else:
                    ta, tb = (z0 - h) / s, (z1 - h) / s
                    if ta > tb:
                        ta, tb = tb, ta
                lo = max(tin, ta)
                hi = min(f_tout[k, j], tb)
                if lo <= hi and lo < t:
                    t, kind, fb = lo, 4, b
                    if lo == tin:
                        face = 0
                        fnx, fny = f_nrm[k, j, 0], f_nrm[k, j, 1]
                    else:
                        face = 1 if s < 0 else 2
            dxw, dyw = dirs[k, 0], dirs[k, 1]
            px, py, pz = ox + t * dxw, oy + t * dyw, h + t * s
            out_depth[v, u] = t * math.sqrt(1.0 + s * s)
            cr, cg, cb = 0.0, 0.0, 0.0  # albedo
            er, eg, eb = 0.0, 0.0, 0.0  # emission
            nx, ny, nz = 0.0, 0.0, 0.0
            room = R
            ao = 1.0
            pcls = PIX_WALL
            lit = True
            if kind == 1 or kind == 2:
                room = _room_of(room_map, rm_x0, rm_y0, rm_res, px, py, R)
                if kind == 1:
                    pcls = PIX_FLOOR
                    nz = 1.0
                    ft = int(room_params[room, 4])
                    if room_params[room, 13] > 0.5:
                        cr, cg, cb = _tex(textures, tex_scale, ft, py, px)
                    else:
                        cr, cg, cb = _tex(textures, tex_scale, ft, px, py)
                    g = room_params[room, 5]
                    cr, cg, cb = cr * g, cg * g, cb * g
                    dd = D - t
                    ao = 1.0 - 0.35 * math.exp(-dd / 0.18)
                    for j in range(nf[k]):
                        tin = f_tin[k, j]
                        b = f_box[k, j]
                        if t < tin:
                            ao *= 1.0 - 0.3 * math.exp(-(tin - t) / 0.12)
                            break
                        if t <= f_tout[k, j] and boxes[b, 6] > 0.02:
                            ao *= 0.55  # under a table or chair
                    if sun_i > 0.0:  # direct sun through a window of this room
                        for o in range(openings.shape[0]):
                            if openings[o, 5] != 0.0 or op_room[o] != room:
                                continue
                            ax, ay, ux, uy = openings[o, 0], openings[o, 1], openings[o, 2], openings[o, 3]
                            w = openings[o, 4]
                            wnx, wny = -uy, ux
                            den = sun_x * wnx + sun_y * wny
                            if abs(den) < 1e-9:
                                continue
                            tt = -((px - ax) * wnx + (py - ay) * wny) / den
                            if tt <= 0.0:
                                continue
                            zz = tt * sun_z
                            if zz < sill or zz > top:
                                continue
                            ss = (px + tt * sun_x - ax) * ux + (py + tt * sun_y - ay) * uy
                            if ss < 0.05 or ss > w - 0.05:
                                continue
                            cf = openings[o, 6]
                            if cf > 0.0 and (ss < cf * w or ss > (1 - cf) * w):
                                continue
                            er += sun_i * cr * 0.9
                            eg += sun_i * cg * 0.85
                            eb += sun_i * cb * 0.75
                            break
                else:
                    pcls = PIX_CEILING
                    nz = -1.0
                    ct = int(home[14])
                    cr, cg, cb = _tex(textures, tex_scale, ct, px, py)
                    g = home[15]
                    cr, cg, cb = cr * g, cg * g, cb * g
                    dd = D - t
                    ao = 1.0 - 0.25 * math.exp(-dd / 0.25)
                    for l in range(light_start[room], light_start[room + 1]):
                        if lights[l, 10] > 0.0:
                            qx, qy = px - lights[l, 0], py - lights[l, 1]
                            if qx * qx + qy * qy < 0.02:
                                if lights[l, 10] == 1.0:
                                    er, eg, eb = fix_i, fix_i * 0.97, fix_i * 0.9
                                    lit = False
                                else:
                                    cr, cg, cb = 0.85, 0.85, 0.85
            elif kind == 0:
                sc = surf[k]
                nx, ny = nrm[k, 0], nrm[k, 1]
                room = wall_room[k]
                wt = int(room_params[room, 0])
                cr, cg, cb = _tex(textures, tex_scale, wt, along[k], pz)
                cr *= room_params[room, 1]
                cg *= room_params[room, 2]
                cb *= room_params[room, 3]
                if pz < room_params[room, 8]:
                    cr, cg, cb = _tex(textures, tex_scale, int(room_params[room, 9]), along[k], pz)
                elif pz < bb_h:
                    cr, cg, cb = home[5], home[6], home[7]
                ao = (1.0 - 0.22 * math.exp(-pz / 0.12)) * (1.0 - 0.18 * math.exp(-(ceil - pz) / 0.12))
                o = op_idx[k]
                if sc == _UNKNOWN:
                    pcls = PIX_NONE
                    cr, cg, cb = 0.02, 0.02, 0.02
                elif sc == _WINDOW and o >= 0:
                    ax, ay, ux, uy, w = openings[o, 0], openings[o, 1], openings[o, 2], openings[o, 3], openings[o, 4]
                    ss = (px - ax) * ux + (py - ay) * uy
                    if pz >= sill and pz <= top:
                        pcls = PIX_WINDOW
                        fw = 0.05
                        cf, bf = openings[o, 6], openings[o, 7]
                        if (
                            ss < fw
                            or ss > w - fw
                            or pz < sill + fw
                            or pz > top - fw
                            or (w > 1.1 and abs(ss - w / 2) < fw / 2)
                        ):
                            cr, cg, cb = home[11], home[12], home[13]
                        elif cf > 0.0 and (ss < cf * w or ss > (1.0 - cf) * w):
                            fold = 0.8 + 0.2 * math.sin(ss * 52.0)
                            cr, cg, cb = openings[o, 8] * fold, openings[o, 9] * fold, openings[o, 10] * fold
                            day = home[21]
                            er, eg, eb = cr * day * 0.8, cg * day * 0.8, cb * day * 0.8
                        elif bf > 0.0 and pz > top - bf * (top - sill) and (pz * 40.0) % 1.0 < 0.75:
                            day = home[21]
                            cr, cg, cb = 0.8, 0.8, 0.78
                            er, eg, eb = day * 1.2, day * 1.2, day * 1.15
                        else:
                            day = home[21]
                            lit = False
                            cr, cg, cb = 0.0, 0.0, 0.0
                            if s > openings[o, 11]:
                                q = min(1.0, max(0.0, s))
                                er, eg, eb = day * (2.6 - q), day * (2.8 - q * 0.8), day * 3.2
                            else:
                                n_ = 0.85 + 0.15 * math.sin(ss * 13.0 + pz * 7.0)
                                er, eg, eb = day * 0.6 * n_, day * 0.75 * n_, day * 0.45 * n_
                    elif pz < sill and pz > sill - 0.04:
                        cr, cg, cb = home[11] * 1.05, home[12] * 1.05, home[13] * 1.05
                elif sc == _DOOR and o >= 0:
                    if pz <= door_h:
                        pcls = PIX_DOOR
                        ax, ay, ux, uy = openings[o, 0], openings[o, 1], openings[o, 2], openings[o, 3]
                        w = openings[o, 4]
                        ss = (px - ax) * ux + (py - ay) * uy
                        fw = 0.06
                        if ss < fw or ss > w - fw or pz > door_h - fw:
                            cr, cg, cb = home[8], home[9], home[10]
                        else:
                            dt = int(home[16])
                            cr, cg, cb = _tex(textures, tex_scale, dt, ss, pz)
                            sx = min(ss - fw, w - fw - ss)
                            sz = min(pz, door_h - fw - pz)
                            if abs(sx - 0.12) < 0.012 or abs(sz - 0.15) < 0.012:
                                cr, cg, cb = cr * 0.75, cg * 0.75, cb * 0.75
                            if (
                                abs(pz - 1.0) < 0.03
                                and (abs(ss - 0.13) < 0.05 or abs(w - ss - 0.13) < 0.05)
                                and ((ss < w / 2) == (o % 2 == 0))
                            ):
                                cr, cg, cb = 0.1, 0.1, 0.1
                elif jamb[k] == 1 and pz <= door_h:
                    cr, cg, cb = home[8], home[9], home[10]
            elif kind == 3:
                # lintel over an open doorway: the wall face above the door, framed
                room = _room_of(room_map, rm_x0, rm_y0, rm_res, px - 0.06 * dxw, py - 0.06 * dyw, R)
                nx, ny = -dxw, -dyw
                wt = int(room_params[room, 0])
                cr, cg, cb = _tex(textures, tex_scale, wt, px + py, pz)
                cr *= room_params[room, 1]
                cg *= room_params[room, 2]
                cb *= room_params[room, 3]
                if pz < door_h + 0.06:
                    cr, cg, cb = home[8], home[9], home[10]
                ao = 1.0 - 0.18 * math.exp(-(ceil - pz) / 0.12)
            else:
                pcls = PIX_FURNITURE
                room = int(boxes[fb, 9])
                if room < 0:
                    room = _room_of(room_map, rm_x0, rm_y0, rm_res, px - 0.05 * dxw, py - 0.05 * dyw, R)
                tt = int(box_look[fb, 0])
                if face == 0:
                    nx, ny = fnx, fny
                    cr, cg, cb = _tex(textures, tex_scale, tt, px * ny - py * nx, pz)
                    ao = 1.0 - 0.25 * math.exp(-pz / 0.1)
                elif face == 1:
                    nz = 1.0
                    cr, cg, cb = _tex(
                        textures,
                        tex_scale,
                        tt,
                        px * boxes[fb, 2] + py * boxes[fb, 3],
                        -px * boxes[fb, 3] + py * boxes[fb, 2],
                    )
                else:
                    nz = -1.0
                    cr, cg, cb = _tex(textures, tex_scale, tt, px, py)
                    ao = 0.6
                cr *= box_look[fb, 1]
                cg *= box_look[fb, 2]
                cb *= box_look[fb, 3]
            if lit:
                if kind == 2:  # ceilings see the light bounced off the floor
                    ir, ig, ib = _irradiance(px, py, pz, nx, ny, nz, room, lights, light_start, room_params, 2.2, 1.5)
                    ir, ig, ib = ir * 0.7, ig * 0.7, ib * 0.7
                else:
                    ir, ig, ib = _irradiance(px, py, pz, nx, ny, nz, room, lights, light_start, room_params, 0.0, 1.0)
                out_lin[v, u, 0] = cr * ir * ao + er
                out_lin[v, u, 1] = cg * ig * ao + eg
                out_lin[v, u, 2] = cb * ib * ao + eb
            else:
                out_lin[v, u, 0] = er
                out_lin[v, u, 1] = eg
                out_lin[v, u, 2] = eb
            out_cls[v, u] = pcls


@numba.njit(cache=True, fastmath=True, error_model="numpy")
def mean_luminance(lin: np.ndarray, clip: float) -> float:
    """Mean luminance of every third pixel of every third row, each clipped at ``clip``."""
    H, W = lin.shape[0], lin.shape[1]
    acc, n = 0.0, 0
    for v in range(0, H, 3):
        for u in range(0, W, 3):
            y = 0.2126 * lin[v, u, 0] + 0.7152 * lin[v, u, 1] + 0.0722 * lin[v, u, 2]
            acc += min(y, clip)
            n += 1
    return acc / max(n, 1)


@numba.njit(cache=True, fastmath=True, error_model="numpy")
def tone_pass(
    lin: np.ndarray,
    gain: np.ndarray,
    read_std: float,
    shot: float,
    vignette: float,
    seed: int,
    lut: np.ndarray,
    out: np.ndarray,
) -> None:
    """out (H, W, 3) uint8 = sRGB(gain * lin * vignetting + noise), noise from a hash of
    (seed, pixel index): the same seed gives the same bytes."""
    H, W = lin.shape[0], lin.shape[1]
    nl = lut.shape[0] - 1
    cxn, cyn = (W - 1) / 2.0, (H - 1) / 2.0
    r2max = cxn * cxn + cyn * cyn
    state = np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(0x632BE59BD9B4E019)
    m10 = np.uint64(0x3FF)
    for v in range(H):
        for u in range(W):
            du, dv = u - cxn, v - cyn
            vig = 1.0 - vignette * (du * du + dv * dv) / r2max
            state = state * np.uint64(6364136223846793005) + np.uint64(1442695040888963407)
            z = state ^ (state >> np.uint64(29))
            for c in range(3):
                # one 64-bit draw per pixel: per channel two 10-bit uniforms, a triangular
                # variate of unit variance (close enough to sensor noise)
                a = float((z >> np.uint64(20 * c)) & m10) + float((z >> np.uint64(20 * c + 10)) & m10)
                g = (a / 1023.0 - 1.0) * 2.4494897
                x = lin[v, u, c] * gain[c] * vig
                if x < 0.0:
                    x = 0.0
                x = x + g * (read_std + shot * math.sqrt(x))
                if x <= 0.0:
                    out[v, u, c] = 0
                elif x >= 1.0:
                    out[v, u, c] = 255
                else:
                    out[v, u, c] = lut[int(x * nl)]


@numba.njit(cache=True, inline="always", fastmath=True, error_model="numpy")
def _grid(a: np.ndarray, x0: float, y0: float, res: float, x: float, y: float) -> float:
    c = int(math.floor((x - x0) / res))
    r = int(math.floor((y - y0) / res))
    if r < 0 or c < 0 or r >= a.shape[0] or c >= a.shape[1]:
        return 0.0
    return float(a[r, c])


@numba.njit(cache=True, fastmath=True, error_model="numpy")
def photo_pass(
    lin: np.ndarray,
    dmap: np.ndarray,
    cmap: np.ndarray,
    rot: np.ndarray,
    fx: float,
    cx: float,
    cy: float,
    cam: np.ndarray,
    yaw: float,
    ao_map: np.ndarray,
    rm_x0: float,
    rm_y0: float,
    rm_res: float,
    ao_strength: float,
    bounce: np.ndarray,
    bounce_strength: float,
    window_gain: np.ndarray,
    window_level: float,
) -> None:
    """The photo styles' lighting on ``lin`` (in place), from each pixel's depth and class:
    soft ambient occlusion from ``ao_map`` (darker at corners, at the wall-floor and
    wall-ceiling junctions, around furniture), the floor's colour bounced onto walls and the
    ceiling (``bounce``: the RGB tint of the camera's room), and ``window_gain`` (RGB) on window pixels brighter than
    ``window_level`` (the sky and the ground outside)."""
    H, W = cmap.shape
    ox, oy, h, ceil = cam[0], cam[1], cam[2], cam[3]
    fwx, fwy = math.cos(yaw), math.sin(yaw)
    rtx, rty = math.sin(yaw), -math.cos(yaw)
    use_ao = ao_strength > 0.0 and ao_map.shape[0] > 1
    use_bounce = bounce_strength > 0.0
    for v in range(H):
        yc = (v - cy) / fx
        for u in range(W):
            c = cmap[v, u]
            if c == PIX_NONE:
                continue
            if c == PIX_WINDOW:
                y = 0.2126 * lin[v, u, 0] + 0.7152 * lin[v, u, 1] + 0.0722 * lin[v, u, 2]
                if y > window_level:
                    for ch in range(3):
                        lin[v, u, ch] *= window_gain[ch]
                    continue
            xc = (u - cx) / fx
            xl = rot[0, 0] * xc + rot[0, 1] * yc + rot[0, 2]
            yl = rot[1, 0] * xc + rot[1, 1] * yc + rot[1, 2]
            zl = rot[2, 0] * xc + rot[2, 1] * yc + rot[2, 2]
            hn = math.sqrt(xl * xl + zl * zl) + 1e-12
            s = -yl / hn
            dx, dy = (zl * fwx + xl * rtx) / hn, (zl * fwy + xl * rty) / hn
            t = dmap[v, u] / math.sqrt(1.0 + s * s)
            px, py, pz = ox + t * dx, oy + t * dy, h + t * s
            f = 1.0
            if use_ao:
                if c == PIX_FLOOR or c == PIX_CEILING:
                    occ = min(1.0, 1.8 * _grid(ao_map, rm_x0, rm_y0, rm_res, px, py))
                    f = 1.0 - ao_strength * (0.75 if c == PIX_FLOOR else 0.5) * occ * math.sqrt(occ)
                elif c == PIX_FURNITURE:
                    if pz < 1.2:
                        occ = min(1.0, 1.5 * _grid(ao_map, rm_x0, rm_y0, rm_res, px - 0.05 * dx, py - 0.05 * dy))
                        f = 1.0 - ao_strength * 0.5 * occ * math.exp(-pz / 0.4)
                else:
                    occ = _grid(ao_map, rm_x0, rm_y0, rm_res, px - 0.12 * dx, py - 0.12 * dy)
                    dark = 0.4 * min(1.0, max(0.0, (occ - 0.18) / 0.3))
                    if pz < 1.0:
                        dark += 0.4 * math.exp(-pz / 0.22)
                    elif ceil - pz < 1.2:
                        dark += 0.3 * math.exp(-(ceil - pz) / 0.3)
                    f = 1.0 - ao_strength * min(0.8, dark)
            if use_bounce and c != PIX_FLOOR:
                w = bounce_strength * (0.5 if c == PIX_CEILING else max(0.0, 1.0 - pz / 2.4))
                lin[v, u, 0] *= f * (1.0 + w * (bounce[0] - 1.0))
                lin[v, u, 1] *= f * (1.0 + w * (bounce[1] - 1.0))
                lin[v, u, 2] *= f * (1.0 + w * (bounce[2] - 1.0))
            elif f != 1.0:
                lin[v, u, 0] *= f
                lin[v, u, 1] *= f
                lin[v, u, 2] *= f


@numba.njit(cache=True, fastmath=True, error_model="numpy")
def saturate(img: np.ndarray, factor: float) -> None:
    """Scale the saturation of a uint8 RGB image in place (1 unchanged, 0 grey)."""
    H, W = img.shape[0], img.shape[1]
    for v in range(H):
        for u in range(W):
            r, g, b = float(img[v, u, 0]), float(img[v, u, 1]), float(img[v, u, 2])
            y = (1.0 - factor) * (0.299 * r + 0.587 * g + 0.114 * b) + 0.5
            r, g, b = y + factor * r, y + factor * g, y + factor * b
            img[v, u, 0] = 0 if r <= 0.0 else 255 if r >= 255.0 else int(r)
            img[v, u, 1] = 0 if g <= 0.0 else 255 if g >= 255.0 else int(g)
            img[v, u, 2] = 0 if b <= 0.0 else 255 if b >= 255.0 else int(b)
