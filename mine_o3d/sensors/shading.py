"""The shading kernels of the ray-shaded renderer (mine_o3d/sensors/raytrace.py), compiled by Numba: one
loop over the pixels per step, in parallel over the cores, each pixel computed on its own (so that any
number of threads gives the same bytes).

1. :func:`surface`: from a ray's hit (geometry id, triangle, barycentrics, z-depth) the point, the
   interpolated vertex normal, the material's texture sampled trilinearly with the mip level of the ray's
   footprint, the fine relief where the material has one (an albedo factor and a normal tilt);
2. :func:`lamp_needs` and :func:`shadow_rays`: which tunnel lamps reach a pixel and which of them need a
   shadow ray (those whose light would change the pixel by more than ``min_light``);
3. :func:`shade`: ambient + the cap lamp (a spot along the optical axis) + the lamps that are not
   occluded, each through Filament's standard model (Lambert diffuse and a GGX specular lobe with
   Smith-correlated visibility and Schlick's Fresnel), written as 8-bit linear light.

Conventions: every position is in the scene's local frame (float32); ``rot`` and ``org`` are the
world_from_camera rotation and the camera's position in that frame; ray directions are camera-frame
``(x, y, 1)``, so a hit's ``t`` is its z-depth and its point is ``org + t · rot · (x, y, 1)``. Open3D's
barycentrics ``(u, v)`` weigh a triangle's corners ``1 − u − v, u, v``. Texture coordinate ``(s, t)``
samples texel column ``s · width`` and row ``(1 − t) · height`` (the image's top row is t = 1), with
wrap-around, as Open3D's renderer does; textures have power-of-two sizes (mine_o3d/sensors/textures.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..core.jit import JIT
from .sampling import nearest_level, table2, trilinear

MISS = np.uint32(0xFFFFFFFF)  # Open3D's INVALID_ID
# a pixel wider than 2^RELIEF_FADE = 64 relief texels (25 cm) skips the relief: its mip levels there are
# averages of 64² texels and more, an albedo factor of about 1 (the tile's mean) and slopes of about 0
RELIEF_FADE = 6.0
INV_PI = 1.0 / math.pi
# Filament's floor on a punctual light's distance²: the light occupies a volume of 1 cm (a surface closer than
# that is lit as at 1 cm, not without bound)
MIN_D2 = np.float32(1e-4)  # float32, as the distances² it is compared with


@njit(parallel=True, **JIT)
def surface(gid, prim, puv, t_hit, face, dxy, rot, org, max_range, prim_base, prim_map, tri_vert, vnorm, tri_uv,
            tri_mat, tri_grad, tri_lod, mat_tex, mat_relief, mat_shift, mat_rough, mat_metal, tex, tex_lod, srgb,
            relief_set, relief_lod, inv_tile, pix_angle, pos, nrm, geo, base, rough, metal, hit):
    """Per ray i: ``hit[i]``, and where it hit, its point, shading normal (facing the camera), geometric
    normal (``face``, the raycaster's unit triangle normal, turned towards the camera), linear base colour,
    roughness and metallic. tex and relief_set: (data, offset, width, height, levels) of a TextureSet (tex's
    texels sRGB codes, decoded by the table ``srgb``; relief_set's floats).
    Levels of detail are log2 of texels a pixel covers, sums of the pixel's own (metres) and per-table
    terms: tri_lod (a triangle's UV units per metre), tex_lod and relief_lod (a texture's level-0 texels
    per UV unit; a relief tile's per metre); inv_tile: relief tiles per metre (of UV)."""
    td, toff, tw, th, tlv = tex
    rd, roff, rw, rh, rlv = relief_set
    for i in prange(gid.shape[0]):
        g, z = gid[i], t_hit[i]
        if g == MISS or not (z <= max_range):
            hit[i] = False
            continue
        hit[i] = True
        tri = prim_map[prim_base[g] + prim[i]]
        va, vb, vc = tri_vert[tri, 0], tri_vert[tri, 1], tri_vert[tri, 2]
        u, v = puv[i, 0], puv[i, 1]
        w0 = 1.0 - u - v
        x, y = dxy[i, 0], dxy[i, 1]
        d0 = rot[0, 0] * x + rot[0, 1] * y + rot[0, 2]
        d1 = rot[1, 0] * x + rot[1, 1] * y + rot[1, 2]
        d2 = rot[2, 0] * x + rot[2, 1] * y + rot[2, 2]
        pos[i, 0], pos[i, 1], pos[i, 2] = org[0] + z * d0, org[1] + z * d1, org[2] + z * d2
        gx, gy, gz = face[i, 0], face[i, 1], face[i, 2]
        cosi = (gx * d0 + gy * d1 + gz * d2) / math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        if cosi > 0:  # the geometric normal, turned towards the camera
            gx, gy, gz = -gx, -gy, -gz
        geo[i, 0], geo[i, 1], geo[i, 2] = gx, gy, gz
        n0 = w0 * vnorm[va, 0] + u * vnorm[vb, 0] + v * vnorm[vc, 0]
        n1 = w0 * vnorm[va, 1] + u * vnorm[vb, 1] + v * vnorm[vc, 1]
        n2 = w0 * vnorm[va, 2] + u * vnorm[vb, 2] + v * vnorm[vc, 2]
        if n0 * gx + n1 * gy + n2 * gz < 0:
            n0, n1, n2 = -n0, -n1, -n2
        m = tri_mat[tri]
        # log2 of the metres a pixel covers there, then of the texels of the texture and of the relief
        lod = math.log2(z * pix_angle / max(abs(cosi), 0.2))
        s = w0 * tri_uv[tri, 0] + u * tri_uv[tri, 2] + v * tri_uv[tri, 4]
        tt = w0 * tri_uv[tri, 1] + u * tri_uv[tri, 3] + v * tri_uv[tri, 5]
        tx = mat_tex[m]
        cr, cg, cb = trilinear(td, srgb, toff, tw, th, tlv, tx, s, tt, lod + tri_lod[tri] + tex_lod[tx])
        r = mat_relief[m]
        if r >= 0 and lod + relief_lod[r] < RELIEF_FADE:
            fac, n0, n1, n2 = _relief(rd, roff, rw, rh, rlv, r, s * inv_tile + mat_shift[m, 0],
                                      tt * inv_tile + mat_shift[m, 1], lod + relief_lod[r], tri_grad, tri, n0, n1, n2)
            cr, cg, cb = cr * fac, cg * fac, cb * fac
        inl = 1.0 / (math.sqrt(n0 * n0 + n1 * n1 + n2 * n2) + 1e-30)
        nrm[i, 0], nrm[i, 1], nrm[i, 2] = n0 * inl, n1 * inl, n2 * inl
        base[i, 0], base[i, 1], base[i, 2] = cr, cg, cb
        rough[i], metal[i] = mat_rough[m], mat_metal[m]


@njit(inline="always", **JIT)
def _relief(rd, roff, rw, rh, rlv, r, rs, rt, lod, tri_grad, tri, n0, n1, n2):
    """(albedo factor, tilted normal) of relief tile ``r`` at tile coordinates (rs, rt) on triangle
    ``tri`` with normal (n0, n1, n2)."""
    fac, su, sv = nearest_level(rd, roff, rw, rh, rlv, r, rs, rt, lod)
    # the height's world gradient: its slopes along u and v times the gradients of u and v
    e0 = su * tri_grad[tri, 0] + sv * tri_grad[tri, 3]
    e1 = su * tri_grad[tri, 1] + sv * tri_grad[tri, 4]
    e2 = su * tri_grad[tri, 2] + sv * tri_grad[tri, 5]
    inn = 1.0 / (math.sqrt(n0 * n0 + n1 * n1 + n2 * n2) + 1e-30)
    n0, n1, n2 = n0 * inn, n1 * inn, n2 * inn
    gn = e0 * n0 + e1 * n1 + e2 * n2  # the gradient's part in the tangent plane tilts the normal
    return fac, n0 - (e0 - gn * n0), n1 - (e1 - gn * n1), n2 - (e2 - gn * n2)


@njit(inline="always", **JIT)
def _window(d2, r2):
    """Filament's smooth distance window of a light of radius² r2 at distance² d2."""
    x = d2 / r2
    f = 1.0 - x * x
    return f * f if f > 0.0 else 0.0


# need[i, l], what lamp l does for pixel i: nothing (out of reach, behind the surface), lights it with no
# shadow ray (too little light to matter), wants a shadow ray, lights it (ray unblocked), is occluded
DARK, LIT, ASK, SEEN, HIDDEN = 0, 1, 2, 3, 4


@njit(parallel=True, **JIT)
def lamp_needs(pos, nrm, base, rough, hit, org, cap_dir, cap_int, cap_cones, lamp_pos, lamp_int, r2, min_light,
               rel_light, need):
    """need[i, l] (DARK, LIT or ASK): a lamp asks for a shadow ray where its light exceeds ``min_light`` and
    ``rel_light`` × the cap lamp's light there (both as Lambert bounds)."""
    cap_min = min(cap_int[0], cap_int[1], cap_int[2])
    lamp_max = np.empty(lamp_pos.shape[0], np.float64)
    for j in range(lamp_pos.shape[0]):
        lamp_max[j] = max(lamp_int[j, 0], lamp_int[j, 1], lamp_int[j, 2])
    for i in prange(pos.shape[0]):
        for j in range(lamp_pos.shape[0]):
            need[i, j] = DARK
        if not hit[i]:
            continue
        a = max(rough[i] * rough[i], 0.002)
        peak = max(base[i, 0], base[i, 1], base[i, 2])
        bound = peak * INV_PI + 0.01 * INV_PI / (a * a)  # the BRDF's largest value, diffuse + specular
        vx, vy, vz = org[0] - pos[i, 0], org[1] - pos[i, 1], org[2] - pos[i, 2]
        vd2 = vx * vx + vy * vy + vz * vz + 1e-30
        ivl = 1.0 / math.sqrt(vd2)
        cos_t = -(vx * cap_dir[0] + vy * cap_dir[1] + vz * cap_dir[2]) * ivl
        nov = max((vx * nrm[i, 0] + vy * nrm[i, 1] + vz * nrm[i, 2]) * ivl, 0.0)
        other = peak * INV_PI * cap_min * _beam(cos_t, cap_cones) * nov / max(vd2, MIN_D2)
        floor = max(min_light, rel_light * other)
        for j in range(lamp_pos.shape[0]):
            lx, ly, lz = lamp_pos[j, 0] - pos[i, 0], lamp_pos[j, 1] - pos[i, 1], lamp_pos[j, 2] - pos[i, 2]
            d2 = lx * lx + ly * ly + lz * lz
            if d2 >= r2:
                continue
            ndl = lx * nrm[i, 0] + ly * nrm[i, 1] + lz * nrm[i, 2]  # n·l × the distance
            if ndl <= 0.0:
                continue
            light = bound * lamp_max[j] * ndl * _window(d2, r2) / (max(d2, MIN_D2) * math.sqrt(d2))
            need[i, j] = ASK if light > floor else LIT


@njit(**JIT)
def coarse_asks(need, width):
    """Flat indices (pixel · lamps + lamp) of the asks at even rows and even columns: the first shadow rays."""
    n, lamps = need.shape
    count = 0
    for r in range(0, (n + width - 1) // width, 2):
        for i in range(r * width, min(r * width + width, n), 2):
            for j in range(lamps):
                count += need[i, j] == ASK
    out = np.empty(count, np.int64)
    k = 0
    for r in range(0, (n + width - 1) // width, 2):
        for i in range(r * width, min(r * width + width, n), 2):
            for j in range(lamps):
                if need[i, j] == ASK:
                    out[k] = i * lamps + j
                    k += 1
    return out


@njit(parallel=True, **JIT)
def fill_asks(need, width):
    """Every other ask takes the answer of the coarse pixels around it (the 1, 2 or 4 at even rows and
    columns next to it) where they were all asked and agree; the rest stay ASK for rays of their own."""
    lamps, rows = need.shape[1], need.shape[0] // width
    for i in prange(need.shape[0]):
        r, c = i // width, i % width
        if r % 2 == 0 and c % 2 == 0:
            continue
        r0, r1 = (r, r) if r % 2 == 0 else (r - 1, r + 1)
        c0, c1 = (c, c) if c % 2 == 0 else (c - 1, c + 1)
        for j in range(lamps):
            if need[i, j] != ASK:
                continue
            seen = hidden = other = 0
            for rr in (r0, r1):
                for cc in (c0, c1):
                    if rr >= rows or cc >= width:
                        other += 1
                        continue
                    q = need[rr * width + cc, j]
                    seen += q == SEEN
                    hidden += q == HIDDEN
                    other += q != SEEN and q != HIDDEN
            if other == 0 and seen == 0:
                need[i, j] = HIDDEN
            elif other == 0 and hidden == 0:
                need[i, j] = SEEN


@njit(**JIT)
def all_asks(need):
    """Flat indices of every ask left."""
    flat = need.reshape(-1)
    count = 0
    for k in range(flat.shape[0]):
        count += flat[k] == ASK
    out = np.empty(count, np.int64)
    n = 0
    for k in range(flat.shape[0]):
        if flat[k] == ASK:
            out[n] = k
            n += 1
    return out


@njit(**JIT)
def edge_pixels(gid, prim, t_hit, max_range, prim_base, prim_map, tri_obj, width, step):
    """Flat indices, ascending, of the pixels of an image ``width`` wide that differ from a neighbour to the
    right, below or diagonally below in the object hit (a miss being one more) or by more than ``step`` ×
    the nearer z-depth: the outlines and depth steps that one ray a pixel aliases."""
    n = gid.shape[0]
    key = np.empty(n, np.int64)
    for i in range(n):
        key[i] = -1 if gid[i] == MISS or not (t_hit[i] <= max_range) else tri_obj[prim_map[prim_base[gid[i]] + prim[i]]]
    rows = n // width
    mark = np.zeros(n, np.bool_)
    for r in range(rows):
        for c in range(width):
            i = r * width + c
            for k in range(3):
                rr, cc = r + (k > 0), c + (k != 1)
                if rr >= rows or cc >= width:
                    continue
                j = rr * width + cc
                if key[i] != key[j] or (key[i] >= 0 and abs(t_hit[i] - t_hit[j]) > step * min(t_hit[i], t_hit[j])):
                    mark[i] = True
                    mark[j] = True
    return np.flatnonzero(mark)


@njit(inline="always", **JIT)
def _beam(cos_t, cones):
    """The cap lamp's beam at the angle of cosine cos_t: a sum of Filament-style spot profiles."""
    beam = 0.0
    for k in range(cones.shape[0]):
        sm = (cos_t - cones[k, 0]) / max(cones[k, 1] - cones[k, 0], 1e-4)
        sm = min(max(sm, 0.0), 1.0)
        beam += cones[k, 2] * sm * sm
    return beam


@njit(parallel=True, **JIT)
def shadow_rays(flat, lamps, pos, geo, lamp_pos, housing, rays):
    """rays[k]: from pixel flat[k] // lamps (lifted off its surface) towards lamp flat[k] % lamps, the
    direction's length the distance less ``housing`` (so that t = 1 ends the ray that far short of it)."""
    for k in prange(flat.shape[0]):
        i, j = flat[k] // lamps, flat[k] % lamps
        far = max(abs(pos[i, 0]), abs(pos[i, 1]), abs(pos[i, 2]))
        lift = 3e-3 + 4e-7 * far  # above float32's rounding of the point, a few ULP at any distance from the origin
        o0, o1, o2 = pos[i, 0] + geo[i, 0] * lift, pos[i, 1] + geo[i, 1] * lift, pos[i, 2] + geo[i, 2] * lift
        d0, d1, d2 = lamp_pos[j, 0] - o0, lamp_pos[j, 1] - o1, lamp_pos[j, 2] - o2
        dist = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) + 1e-30
        k_len = max(dist - housing, 0.0) / dist
        rays[k, 0], rays[k, 1], rays[k, 2] = o0, o1, o2
        rays[k, 3], rays[k, 4], rays[k, 5] = d0 * k_len, d1 * k_len, d2 * k_len


@njit(inline="always", **JIT)
def _specular(noh, nol, nov, vis_v, a2):
    """GGX distribution × Smith-correlated visibility: a²/(π dd²) · 0.5/(nol·vis_v + nov·vis_l), dd from n·h."""
    dd = noh * noh * (a2 - 1.0) + 1.0
    return 0.5 * a2 / (math.pi * dd * dd * (nol * vis_v + nov * math.sqrt(nol * nol * (1.0 - a2) + a2)))


@njit(inline="always", **JIT)
def _brdf_light(n0, n1, n2, v0, v1, v2, nov, vis_v, lx, ly, lz, d2, br, bg, bb, a2, kd, f0, metal, ir, ig, ib):
    """(r, g, b) light of a source of intensity (ir, ig, ib) (already × attenuation) at (lx, ly, lz) from
    the point (distance² d2), through Filament's standard model. Per pixel, not per light: the unit vector
    towards the camera (v0, v1, v2), ``nov`` = max(n·v, 1e-4), ``vis_v`` = √(nov²(1 − a²) + a²), a² and
    the diffuse and Fresnel factors kd = (1 − metal)/π, f0 = 0.04 (1 − metal)."""
    if d2 <= 0.0:  # the light at the point: no direction to come from
        return 0.0, 0.0, 0.0
    inv = 1.0 / math.sqrt(d2)
    l0, l1, l2 = lx * inv, ly * inv, lz * inv
    nol = n0 * l0 + n1 * l1 + n2 * l2
    if nol <= 0.0:
        return 0.0, 0.0, 0.0
    h0, h1, h2 = v0 + l0, v1 + l1, v2 + l2
    ihl = 1.0 / (math.sqrt(h0 * h0 + h1 * h1 + h2 * h2) + 1e-30)
    noh = max((n0 * h0 + n1 * h1 + n2 * h2) * ihl, 0.0)
    loh = max((l0 * h0 + l1 * h1 + l2 * h2) * ihl, 0.0)
    spec = _specular(noh, nol, nov, vis_v, a2)
    q = 1.0 - loh
    fw = q * q * q * q * q
    e = nol * inv * inv if d2 >= MIN_D2 else nol / MIN_D2
    fr, fg, fb = f0 + br * metal, f0 + bg * metal, f0 + bb * metal
    return ((br * kd + spec * (fr + (1.0 - fr) * fw)) * ir * e, (bg * kd + spec * (fg + (1.0 - fg) * fw)) * ig * e,
            (bb * kd + spec * (fb + (1.0 - fb) * fw)) * ib * e)


@njit(inline="always", **JIT)
def _brdf_eye(nol, nov, vis_v, vd2, br, bg, bb, a2, kd, f0, metal, ir, ig, ib):
    """:func:`_brdf_light` of a source at the camera (the cap lamp; nol = n·v > 0), where l = v: the half
    vector is v, so n·h = n·l and l·h = 1 (no Fresnel rise)."""
    spec = _specular(nol, nol, nov, vis_v, a2)
    e = nol / max(vd2, MIN_D2)
    return ((br * kd + spec * (f0 + br * metal)) * ir * e, (bg * kd + spec * (f0 + bg * metal)) * ig * e,
            (bb * kd + spec * (f0 + bb * metal)) * ib * e)


@njit(inline="always", **JIT)
def _to8(x):
    y = x * 255.0 + 0.5
    return np.uint8(255) if y >= 255.0 else (np.uint8(int(y)) if y > 0.0 else np.uint8(0))


@njit(parallel=True, **JIT)
def shade(pos, nrm, base, rough, metal, hit, org, cap_dir, cap_int, cap_cones, cap_r2, lamp_pos, lamp_int, r2, need,
          ambient, dfg, unlit, out):
    """out[i] (uint8 RGB): the 8-bit linear light of pixel i (0 where its ray hit nothing). cap_cones:
    (k, 3) rows (cos outer, cos inner, weight) of the cap lamp's beam, a sum of Filament-style spot
    profiles (weight · a ramp in cos θ from ``outer`` to ``inner``, squared). The ambient is the same from every
    side and lit as Filament lights its image-based light: the lobe reflects E = F0 · A + B of it (``dfg``:
    textures.dfg_table's (A, B) by roughness and √(n·v)) and the diffuse albedo takes the rest, (1 − E)."""
    for i in prange(pos.shape[0]):
        if not hit[i]:
            out[i, 0], out[i, 1], out[i, 2] = 0, 0, 0
            continue
        br, bg, bb = base[i, 0], base[i, 1], base[i, 2]
        if unlit:
            out[i, 0], out[i, 1], out[i, 2] = _to8(br), _to8(bg), _to8(bb)
            continue
        n0, n1, n2 = nrm[i, 0], nrm[i, 1], nrm[i, 2]
        vx, vy, vz = org[0] - pos[i, 0], org[1] - pos[i, 1], org[2] - pos[i, 2]
        vd2 = vx * vx + vy * vy + vz * vz + 1e-30
        ivl = 1.0 / math.sqrt(vd2)
        v0, v1, v2 = vx * ivl, vy * ivl, vz * ivl
        a = max(rough[i] * rough[i], 0.002)
        a2 = a * a
        m = metal[i]
        f0 = 0.04 * (1.0 - m)
        kd = (1.0 - m) * INV_PI
        ndv = n0 * v0 + n1 * v1 + n2 * v2
        nov = max(ndv, 1e-4)
        sa, sb = table2(dfg, rough[i], math.sqrt(nov))
        er, eg, eb = (f0 + br * m) * sa + sb, (f0 + bg * m) * sa + sb, (f0 + bb * m) * sa + sb
        r = ambient[0] * (br * (1.0 - m) * (1.0 - er) + er)
        g = ambient[1] * (bg * (1.0 - m) * (1.0 - eg) + eg)
        b = ambient[2] * (bb * (1.0 - m) * (1.0 - eb) + eb)
        vis_v = math.sqrt(nov * nov * (1.0 - a2) + a2)
        beam = _beam(-(v0 * cap_dir[0] + v1 * cap_dir[1] + v2 * cap_dir[2]), cap_cones)
        if beam > 0.0 and ndv > 0.0:
            att = beam * _window(vd2, cap_r2)
            lr, lg, lb = _brdf_eye(ndv, nov, vis_v, vd2, br, bg, bb, a2, kd, f0, m, cap_int[0] * att,
                                   cap_int[1] * att, cap_int[2] * att)
            r, g, b = r + lr, g + lg, b + lb
        for j in range(lamp_pos.shape[0]):
            if need[i, j] != LIT and need[i, j] != SEEN:
                continue
            lx, ly, lz = lamp_pos[j, 0] - pos[i, 0], lamp_pos[j, 1] - pos[i, 1], lamp_pos[j, 2] - pos[i, 2]
            d2 = lx * lx + ly * ly + lz * lz
            att = _window(d2, r2)
            lr, lg, lb = _brdf_light(n0, n1, n2, v0, v1, v2, nov, vis_v, lx, ly, lz, d2, br, bg, bb, a2, kd, f0, m,
                                     lamp_int[j, 0] * att, lamp_int[j, 1] * att, lamp_int[j, 2] * att)
            r, g, b = r + lr, g + lg, b + lb
        out[i, 0], out[i, 1], out[i, 2] = _to8(r), _to8(g), _to8(b)
