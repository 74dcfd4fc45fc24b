"""Warp kernels of the ray tracer (paper sec. 6 and 7): the bell as a transparent, refracting,
reflecting body in water, seen by a pinhole camera. float32, SI units (metres).

Optics: Snell refraction and the exact unpolarised Fresnel equations at each interface,
Beer-Lambert absorption inside the bell, total internal reflection. The path follows the
transmitted ray (or the reflected one under total internal reflection) up to ``max_depth``
interfaces; at each interface the reflected part, weighted by the Fresnel reflectance, is
lit by the environment in the mirror direction (one level: reflections are not traced
further). Warp has no reflect/refract built-ins, so they are written here.
"""

import warp as wp


@wp.func
def reflect(d: wp.vec3, n: wp.vec3) -> wp.vec3:
    """Mirror direction of d about the unit normal n."""
    return d - n * (2.0 * wp.dot(d, n))


@wp.func
def refract(d: wp.vec3, n: wp.vec3, eta: float) -> wp.vec3:
    """Snell: the refracted unit direction of unit d through a surface with unit normal n facing
    d's side (dot(d, n) < 0), eta = n_incident / n_transmitted; zero on total internal
    reflection."""
    cos_i = -wp.dot(d, n)
    k = 1.0 - eta * eta * (1.0 - cos_i * cos_i)
    if k < 0.0:
        return wp.vec3(0.0, 0.0, 0.0)
    return d * eta + n * (eta * cos_i - wp.sqrt(k))


@wp.func
def fresnel(cos_i: float, n_i: float, n_t: float) -> wp.vec2:
    """Unpolarised Fresnel reflectance R and transmittance T for incidence cosine cos_i from a
    medium of index n_i into n_t, each from its own amplitude coefficients (s and p):
    R = (r_s^2 + r_p^2) / 2, T = (n_t cos_t) / (n_i cos_i) (t_s^2 + t_p^2) / 2; (1, 0) on total
    internal reflection."""
    sin_t2 = (n_i / n_t) * (n_i / n_t) * (1.0 - cos_i * cos_i)
    if sin_t2 >= 1.0:
        return wp.vec2(1.0, 0.0)
    cos_t = wp.sqrt(1.0 - sin_t2)
    rs = (n_i * cos_i - n_t * cos_t) / (n_i * cos_i + n_t * cos_t)
    rp = (n_t * cos_i - n_i * cos_t) / (n_t * cos_i + n_i * cos_t)
    ts = 2.0 * n_i * cos_i / (n_i * cos_i + n_t * cos_t)
    tp = 2.0 * n_i * cos_i / (n_t * cos_i + n_i * cos_t)
    r = 0.5 * (rs * rs + rp * rp)
    t = (n_t * cos_t) / (n_i * cos_i) * 0.5 * (ts * ts + tp * tp)
    return wp.vec2(r, t)


@wp.func
def environment(d: wp.vec3, top: wp.vec3, bottom: wp.vec3, sun: wp.vec3, sun_color: wp.vec3):
    """Radiance of the surroundings in direction d (linear RGB): a vertical gradient from
    ``bottom`` (looking 20 degrees down or more) to ``top`` (20 degrees up) and a soft sun
    from direction ``sun``."""
    s = wp.clamp(0.5 + 1.5 * d[1], 0.0, 1.0)
    c = bottom * (1.0 - s) + top * s
    glow = wp.max(wp.dot(d, sun), 0.0)
    return c + sun_color * (wp.pow(glow, 64.0) + 0.2 * wp.pow(glow, 4.0))


@wp.func
def vein_density(p: wp.vec3, axis: wp.vec3, count: int, strength: float) -> float:
    """Absorption factor of the veins: 1 + strength on ``count`` radial canals of the bell
    (narrow stripes in the angle about the vertical axis through ``axis``), 1 elsewhere."""
    if count == 0:
        return 1.0
    angle = wp.atan2(p[2] - axis[2], p[0] - axis[0])
    s = wp.sin(0.5 * float(count) * angle)
    return 1.0 + strength * wp.exp(-s * s / 0.02)


@wp.kernel
def render(mesh: wp.uint64, normals: wp.array(dtype=wp.vec3), indices: wp.array(dtype=wp.int32),
           eye: wp.vec3, forward: wp.vec3, right: wp.vec3, up: wp.vec3, tan_half_fov: float,
           width: int, height: int, spp: int, seed: int, max_depth: int,
           n_water: float, n_bell: float, absorption: wp.vec3, axis: wp.vec3, veins: int,
           vein_strength: float, top: wp.vec3, bottom: wp.vec3, sun: wp.vec3,
           sun_color: wp.vec3, image: wp.array2d(dtype=wp.vec3)):
    """Linear RGB of pixel (row, column), row 0 at the top, averaged over ``spp`` jittered
    samples. Normals are the mesh's smooth vertex normals, interpolated (the face normal at
    creases, where they differ by over 60 degrees); a surface is entered where the ray meets it
    against its (outward) normal."""
    row, col = wp.tid()
    state = wp.rand_init(seed, row * width + col)
    aspect = float(width) / float(height)
    total = wp.vec3(0.0, 0.0, 0.0)
    for s in range(spp):
        jx = float(0.5)
        jy = float(0.5)
        if spp > 1:
            jx = wp.randf(state)
            jy = wp.randf(state)
        sx = (2.0 * (float(col) + jx) / float(width) - 1.0) * tan_half_fov * aspect
        sy = (1.0 - 2.0 * (float(row) + jy) / float(height)) * tan_half_fov
        d = wp.normalize(forward + right * sx + up * sy)
        o = eye
        weight = wp.vec3(1.0, 1.0, 1.0)
        colour = wp.vec3(0.0, 0.0, 0.0)
        inside = bool(False)
        done = bool(False)
        for depth in range(max_depth):
            if not done:
                q = wp.mesh_query_ray(mesh, o, d, 1.0e6)
                if not q.result:
                    colour += wp.cw_mul(weight, environment(d, top, bottom, sun, sun_color))
                    done = True
                else:
                    hit = o + d * q.t
                    i0 = indices[3 * q.face]
                    i1 = indices[3 * q.face + 1]
                    i2 = indices[3 * q.face + 2]
                    n = wp.normalize(normals[i0] * q.u + normals[i1] * q.v
                                     + normals[i2] * (1.0 - q.u - q.v))
                    if wp.dot(n, q.normal) < 0.5:   # a crease (the margin): the face's own
                        n = q.normal
                    if inside:   # Beer-Lambert over the path inside the bell
                        k = absorption * (q.t * vein_density(hit, axis, veins, vein_strength))
                        weight = wp.cw_mul(weight, wp.vec3(wp.exp(-k[0]), wp.exp(-k[1]),
                                                           wp.exp(-k[2])))
                    n_i = n_water
                    n_t = n_bell
                    if inside:
                        n_i = n_bell
                        n_t = n_water
                    if wp.dot(d, n) > 0.0:
                        n = -n
                    cos_i = wp.min(-wp.dot(d, n), 1.0)
                    rt = fresnel(cos_i, n_i, n_t)
                    mirror = reflect(d, n)
                    if rt[1] > 0.0:
                        colour += wp.cw_mul(weight, environment(mirror, top, bottom, sun,
                                                                sun_color)) * rt[0]
                        weight = weight * rt[1]
                        d = wp.normalize(refract(d, n, n_i / n_t))
                        inside = not inside
                    else:
                        d = mirror
                    o = hit + d * 1.0e-5
        if not done:
            colour += wp.cw_mul(weight, environment(d, top, bottom, sun, sun_color))
        total += colour
    image[row, col] = total / float(spp)


@wp.kernel
def trace_first_hit(mesh: wp.uint64, origins: wp.array(dtype=wp.vec3),
                    directions: wp.array(dtype=wp.vec3), t: wp.array(dtype=float)):
    """Distance to the first hit of each ray [m] (-1 for a miss): for tests."""
    i = wp.tid()
    q = wp.mesh_query_ray(mesh, origins[i], directions[i], 1.0e6)
    if q.result:
        t[i] = q.t
    else:
        t[i] = -1.0


@wp.kernel
def optics(d: wp.array(dtype=wp.vec3), n: wp.array(dtype=wp.vec3), n_i: wp.array(dtype=float),
           n_t: wp.array(dtype=float), refracted: wp.array(dtype=wp.vec3),
           rt: wp.array(dtype=wp.vec2)):
    """refract and fresnel of each (d, n, n_i, n_t): for tests."""
    i = wp.tid()
    refracted[i] = refract(d[i], n[i], n_i[i] / n_t[i])
    rt[i] = fresnel(-wp.dot(d[i], n[i]), n_i[i], n_t[i])
