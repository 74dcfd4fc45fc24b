"""Bell kernels against brute-force NumPy (point in polygon, distance, crossing pairs, wall
stencils and their adjoint, reflection, the grid following the bell), for batches of
creatures."""

import numpy as np
import warp as wp
from matplotlib.path import Path as MplPath

from jellywarp import stroke as strokes
from jellywarp.batch import Creature
from jellywarp.bell import BellShape, rest_contour
from jellywarp.bodies import empty_presence
from jellywarp.bodies.bell import body_state, wall_state
from jellywarp.kernels import bell as KB
from jellywarp.kernels import bell_coupling as KC
from jellywarp.kernels import bell_move as KM
from jellywarp.kernels import fluid as K
from jellywarp.kernels import operators as KO
from jellywarp.kernels.layout import ACC_FORCE_B, ACC_INSIDE, ACC_REFLECTED, FAULT_STENCIL, NUM_ACC
from jellywarp.kernels.structs import Progress

UNSET = float("nan")   # a struct field the kernel under test is not given: NaN, so it would show


def _grid(n, lo, hi):
    s = np.linspace(lo, hi, n)
    gx, gy = np.meshgrid(s, s)
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


def _segment_distance(p, a, b):
    ab = b - a
    t = np.clip(((p[:, None, :] - a[None]) * ab[None]).sum(-1) / (ab * ab).sum(-1)[None], 0, 1)
    return np.linalg.norm(p[:, None, :] - (a[None] + t[..., None] * ab[None]), axis=2).min(axis=1)


def _crosses(p, q, a, b):
    """Does segment pq meet any edge ab (touching counts: a pair through a vertex is cut too)?"""
    def orient(u, v, w):
        return np.sign((v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1])
                       - (v[..., 1] - u[..., 1]) * (w[..., 0] - u[..., 0]))
    o1, o2, o3, o4 = orient(a, b, p), orient(a, b, q), orient(p, q, a), orient(p, q, b)
    proper = (o1 * o2 <= 0) & (o3 * o4 <= 0)
    collinear = (o1 == 0) & (o2 == 0)
    lo = np.maximum(np.minimum(a, b), np.minimum(p, q))
    hi = np.minimum(np.maximum(a, b), np.maximum(p, q))
    overlap = np.all(lo <= hi, axis=-1)
    return bool(np.any(proper & (~collinear | overlap)))


def _bodies(contours, device, spacing, origins=None):
    """Rigid bodies of the given body-frame contours (one creature each), at ``origins``."""
    tables = [strokes.rigid(c, spacing) for c in contours]
    origins = origins or [(0.0, 0.0)] * len(contours)
    creatures = [Creature(1.0, 1, t, origin=o) for t, o in zip(tables, origins)]
    return tables, strokes.upload(tables, device), body_state(creatures, 1000.0, device)


def _params(**values):
    """The bodies' BodyParams with the given fields; the others NaN (flags 0)."""
    params = KB.BodyParams()
    for name in ("re_base", "h", "rho", "cell_area", "reach", "margin", "cutoff",
                 "sample_offset"):
        setattr(params, name, float(values.pop(name, UNSET)))
    for name in ("wall_pressure", "slip_wall"):
        setattr(params, name, int(values.pop(name, 0)))
    assert not values, values
    return params


def _presence(b_count, device, **fields):
    """A Presence with the given fields (cut, active, distance, contour, near_within); the
    others as without a body (empty arrays, near_within 0)."""
    presence = empty_presence(b_count, device)
    for name, value in fields.items():
        setattr(presence, name, value)
    return presence


def _progress(step, status, device, fault=None, fault_value=None, dt=None):
    """The creatures' Progress of the test's own step, status, fault and dt arrays; dt NaN and
    n_steps 0 when not given."""
    b_count = status.shape[0]
    progress = Progress()
    progress.step, progress.status = step, status
    progress.n_steps = wp.zeros(b_count, dtype=wp.int32, device=device)
    progress.dt = dt if dt is not None else wp.full(b_count, UNSET, dtype=wp.float64,
                                                    device=device)
    progress.fault = fault if fault is not None else wp.zeros(b_count, dtype=wp.int32,
                                                              device=device)
    progress.fault_value = (fault_value if fault_value is not None
                            else wp.zeros(b_count, dtype=wp.float64, device=device))
    return progress


def _placed(stroke, body, b_count, m, device, ahead=0):
    step = wp.zeros(b_count, dtype=wp.int32, device=device)
    contour = wp.zeros((b_count, m), dtype=wp.vec2d, device=device)
    box = wp.zeros((b_count, 2), dtype=wp.vec2d, device=device)
    wp.launch(KB.place_contour, (b_count, m), [stroke, step, ahead, body,
                                               wp.zeros(b_count, dtype=wp.int32, device=device),
                                               contour, box], device=device)
    return step, contour, box


def test_classify_nodes_matches_point_in_polygon_and_distance(device):
    """Two creatures, their bells at different places: inside and within the margin is
    inactive; the distance is exact within the cutoff of the bounding box and a lower bound
    beyond it."""
    bell = rest_contour(BellShape(0.10, 0.03, 0.008, nodes=40))
    places = [(0.1, 0.08), (0.09, 0.11)]
    _, stroke, body = _bodies([bell, bell], device, 0.002, places)
    _, contour, box = _placed(stroke, body, 2, 40, device)
    x = _grid(60, 0.0, 0.2) + 1e-7   # off the vertices
    margin, cutoff = 0.3 * 0.2 / 60, 0.01
    active = wp.zeros((2, len(x)), dtype=wp.int32, device=device)
    dist = wp.zeros((2, len(x)), dtype=wp.float64, device=device)
    wp.launch(KB.classify_nodes, (2, len(x)),
              [wp.array(x, dtype=wp.vec2d, device=device), contour, box, margin, cutoff,
               wp.zeros(2, dtype=wp.int32, device=device), active, dist], device=device)
    for b, place in enumerate(places):
        c = bell + place
        inside = MplPath(c).contains_points(x)
        d_ref = _segment_distance(x, c, np.roll(c, -1, axis=0))
        d = dist.numpy()[b]
        close = d_ref < cutoff
        np.testing.assert_allclose(d[close], d_ref[close], rtol=1e-12, atol=1e-15)
        assert np.all(d[~close] > cutoff) and np.all(d[~close] <= d_ref[~close] + 1e-15)
        assert inside.sum() > 20
        np.testing.assert_array_equal(active.numpy()[b].astype(bool),
                                      ~inside & (d_ref >= margin))


def test_no_neighbour_pair_crosses_the_bell_after_cutting(device):
    h = 0.2 / 60
    bell = rest_contour(BellShape(0.10, 0.03, 0.008, nodes=40))
    _, stroke, body = _bodies([bell], device, h / 2, [(0.1, 0.08)])
    _, contour, box = _placed(stroke, body, 1, 40, device)
    pts = _grid(60, h / 2, 0.2 - h / 2)
    n = len(pts)
    x = wp.array(pts, dtype=wp.vec2d, device=device)
    gp = wp.zeros(n, dtype=wp.vec3, device=device)
    wp.launch(K.to_grid_points, n, [x, gp], device=device)
    grid = wp.HashGrid(64, 64, 1, device=device)
    grid.build(gp, radius=float(2.1 * h))
    re = wp.full(n, 2.1 * h, dtype=wp.float64, device=device)
    nbr = wp.zeros((n, 32), dtype=wp.int32, device=device)
    count = wp.zeros(n, dtype=wp.int32, device=device)
    overflow = wp.zeros(1, dtype=wp.int32, device=device)
    wp.launch(KO.find_neighbours, n, [grid.id, gp, x, re, nbr, count, overflow], device=device)
    status = wp.zeros(1, dtype=wp.int32, device=device)
    active = wp.zeros((1, n), dtype=wp.int32, device=device)
    dist = wp.zeros((1, n), dtype=wp.float64, device=device)
    wp.launch(KB.classify_nodes, (1, n), [x, contour, box, 0.0, 1.0, status, active, dist],
              device=device)
    everyone = wp.full((1, n), 1, dtype=wp.int32, device=device)
    cut = wp.zeros((1, n, 32), dtype=wp.uint8, device=device)
    wp.launch(KB.cut_pairs, (1, n), [x, nbr, count, contour, 2.2 * h, dist, everyone, status,
                                     cut], device=device)
    c = bell + (0.1, 0.08)
    a, b = c, np.roll(c, -1, axis=0)
    nb, cnt, cuts = nbr.numpy(), count.numpy(), cut.numpy()[0]
    dropped = 0
    for i in range(n):
        for k in range(cnt[i]):
            crosses = _crosses(pts[i], pts[nb[i, k]], a, b)
            assert cuts[i, k] == crosses, (i, k)
            dropped += crosses
    assert dropped > 100
    # a node under the body loses every pair, and so does each pair to such a node
    act = active.numpy()[0].astype(bool)
    wp.launch(KB.cut_pairs, (1, n), [x, nbr, count, contour, 2.2 * h, dist, active, status, cut],
              device=device)
    cuts = cut.numpy()[0]
    for i in range(n):
        for k in range(cnt[i]):
            if not act[i] or not act[nb[i, k]]:
                assert cuts[i, k] == 1


def _cylinder_wall(device, h=0.2 / 50):
    """A cylinder's wall elements against a 50 x 50 grid: stencils, node positions, flags."""
    circle = strokes.circle(0.025, 64)
    tables, stroke, body = _bodies([circle], device, h / 2, [(0.1, 0.1)])
    step, contour, box = _placed(stroke, body, 1, 64, device)
    pts = _grid(50, h / 2, 0.2 - h / 2)
    n = len(pts)
    x = wp.array(pts, dtype=wp.vec2d, device=device)
    status = wp.zeros(1, dtype=wp.int32, device=device)
    active = wp.zeros((1, n), dtype=wp.int32, device=device)
    dist = wp.zeros((1, n), dtype=wp.float64, device=device)
    wp.launch(KB.classify_nodes, (1, n), [x, contour, box, 0.3 * h, 1.0, status, active, dist],
              device=device)
    gp = wp.zeros(n, dtype=wp.vec3, device=device)
    wp.launch(K.to_grid_points, n, [x, gp], device=device)
    grid = wp.HashGrid(64, 64, 1, device=device)
    grid.build(gp, radius=float(2.1 * h))
    mw = tables[0].wall_x.shape[1]
    wall = wall_state(1, mw, device)
    fault = wp.zeros(1, dtype=wp.int32, device=device)
    fault_value = wp.zeros(1, dtype=wp.float64, device=device)
    wp.launch(KB.wall_stencil, (1, mw),
              [grid.id, gp, x, _presence(1, device, active=active, contour=contour), stroke, body,
               _params(re_base=2.1 * h, wall_pressure=0),
               _progress(step, status, device, fault, fault_value), wall], device=device)
    return dict(table=tables[0], stroke=stroke, body=body, step=step, pts=pts, x=x,
                active=active, wall=wall, fault=fault, status=status, h=h, mw=mw,
                contour=circle + (0.1, 0.1))


def test_wall_stencil_sees_the_water_side_and_its_scatter_is_the_adjoint(device, rng):
    """Stencils against brute force; the wall source of eq. 9 is the adjoint of carrying node
    pressures to the wall: sum_i P_i S_i A dt / rho = sum_k P_k f_k, f_k = -n_y ds the flux of
    a unit body velocity, to round-off."""
    c = _cylinder_wall(device)
    table, pts, h, wall = c["table"], c["pts"], c["h"], c["wall"]
    idx, w, cnt = wall.index.numpy()[0], wall.psi.numpy()[0], wall.count.numpy()[0]
    act = c["active"].numpy()[0].astype(bool)
    a, b = c["contour"], np.roll(c["contour"], -1, axis=0)
    m = table.wall_count[0]
    assert c["fault"].numpy()[0] == 0
    for k in range(m):
        xk = table.wall_x[0, k] + (0.1, 0.1)
        seen = xk + table.wall_n[0, k] * 2.1 * h * 1e-6
        near = np.nonzero(act & (np.linalg.norm(pts - xk, axis=1) < 2.1 * h))[0]
        expect = {i for i in near if not _crosses(pts[i], seen, a, b)}
        assert set(idx[k, :cnt[k]]) == expect
        assert cnt[k] >= 3 and abs(w[k, :cnt[k]].sum() - 1) < 1e-13
        assert not MplPath(c["contour"]).contains_points(pts[idx[k, :cnt[k]]]).any()
    assert (cnt[m:] == 0).all()

    n = len(pts)
    rho, dt = 1000.0, 0.01
    u_star = wp.zeros((1, n), dtype=wp.vec2d, device=device)
    rhs_a = wp.zeros((1, n + 1), dtype=wp.float64, device=device)
    rhs_b = wp.zeros((1, n + 1), dtype=wp.float64, device=device)
    progress = _progress(c["step"], c["status"], device,
                         dt=wp.array([dt], dtype=wp.float64, device=device))
    wp.launch(KC.wall_source, (1, c["mw"]),
              [wall, u_star, c["stroke"], c["body"], _params(cell_area=h * h, rho=rho), progress,
               rhs_a, rhs_b], device=device)
    assert not rhs_a.numpy().any()   # still water and a rigid wall: no flux
    pressure = rng.normal(size=n + 1)
    acc = wp.zeros((1, NUM_ACC), dtype=wp.float64, device=device)
    p = wp.array(pressure[None], dtype=wp.float64, device=device)
    wp.launch(KC.wall_pressure_force, (1, c["mw"]), [wall, p, p, c["stroke"], c["step"],
                                                     c["body"], _params(), c["status"], acc],
              device=device)
    lhs = np.dot(pressure[:n], rhs_b.numpy()[0, :n]) * h * h * dt / rho
    force_b = acc.numpy()[0, ACC_FORCE_B]
    assert abs(lhs - force_b) < 1e-12 * np.abs(wall.p_b.numpy()[0] * table.wall_ds[0]).sum()
    flux = -table.wall_n[0, :m, 1] * table.wall_ds[0, :m]
    total = rhs_b.numpy()[0, :n].sum() * h * h * dt / rho
    assert abs(total - flux.sum()) < 1e-12 * np.abs(flux).sum()
    ones = wp.array(np.ones((1, n + 1)), dtype=wp.float64, device=device)
    wp.launch(KC.wall_pressure_force, (1, c["mw"]), [wall, ones, ones, c["stroke"], c["step"],
                                                     c["body"], _params(), c["status"], acc],
              device=device)
    np.testing.assert_allclose(wall.p_a.numpy()[0, :m], 1.0, rtol=1e-13)


def test_a_wall_element_that_sees_no_water_is_a_fault_of_its_creature_alone(device):
    """Two cylinders, the second's grid all under it: only the second is flagged."""
    h = 0.2 / 50
    circle = strokes.circle(0.025, 64)
    tables, stroke, body = _bodies([circle, circle], device, h / 2, [(0.1, 0.1), (0.1, 0.1)])
    step, contour, _ = _placed(stroke, body, 2, 64, device)
    pts = _grid(50, h / 2, 0.2 - h / 2)
    n = len(pts)
    x = wp.array(pts, dtype=wp.vec2d, device=device)
    flags = np.ones((2, n), dtype=np.int32)
    flags[1] = 0
    active = wp.array(flags, dtype=wp.int32, device=device)
    gp = wp.zeros(n, dtype=wp.vec3, device=device)
    wp.launch(K.to_grid_points, n, [x, gp], device=device)
    grid = wp.HashGrid(64, 64, 1, device=device)
    grid.build(gp, radius=float(2.1 * h))
    mw = tables[0].wall_x.shape[1]
    wall = wall_state(2, mw, device)
    fault = wp.zeros(2, dtype=wp.int32, device=device)
    fault_value = wp.zeros(2, dtype=wp.float64, device=device)
    progress = _progress(step, wp.zeros(2, dtype=wp.int32, device=device), device, fault,
                         fault_value)
    wp.launch(KB.wall_stencil, (2, mw),
              [grid.id, gp, x, _presence(2, device, active=active, contour=contour), stroke, body,
               _params(re_base=2.1 * h, wall_pressure=0), progress, wall], device=device)
    assert list(fault.numpy()) == [0, FAULT_STENCIL]


def test_reflection_mirrors_particles_out_of_the_bell_and_reverses_their_normal_speed(device, rng):
    """Particles inside the contour are mirrored across the nearest edge (NumPy transcription
    where the mirror lands outside) and leave it; their velocity relative to that edge's own
    velocity (its normal deformation velocity and the body's) keeps its tangential part and
    has its normal part reversed to point out; particles outside are untouched."""
    contour = rest_contour(BellShape(0.1, 0.03, 0.008, 40))
    tables, stroke, body = _bodies([contour], device, 0.001)
    edge_v = rng.normal(scale=0.02, size=(len(contour), 2))
    stroke.edge_velocity = wp.array(edge_v[None, None], dtype=wp.vec2d, device=device)
    body.v = wp.array([0.013], dtype=wp.float64, device=device)
    _, placed, box = _placed(stroke, body, 1, 40, device, ahead=1)
    x = rng.uniform([-0.06, -0.01], [0.06, 0.04], size=(4000, 2))
    u = rng.normal(scale=0.05, size=x.shape)
    inside = MplPath(contour).contains_points(x)
    assert inside.sum() > 50
    xd = wp.array(x[None], dtype=wp.vec2d, device=device)
    ud = wp.array(u[None], dtype=wp.vec2d, device=device)
    acc = wp.zeros((1, NUM_ACC), dtype=wp.float64, device=device)
    step = wp.zeros(1, dtype=wp.int32, device=device)
    wp.launch(KM.reflect_off_contour, (1, len(x)),
              [xd, ud, placed, box, stroke, step, body, wp.zeros(1, dtype=wp.int32,
                                                                  device=device), acc],
              device=device)
    xo, uo = xd.numpy()[0], ud.numpy()[0]
    assert acc.numpy()[0, ACC_REFLECTED] == inside.sum()
    np.testing.assert_array_equal(xo[~inside], x[~inside])
    np.testing.assert_array_equal(uo[~inside], u[~inside])
    assert not MplPath(contour).contains_points(xo).any()
    wp.launch(KM.count_inside, (1, len(x)), [xd, placed, box, wp.zeros(1, dtype=wp.int32,
                                                                        device=device), acc],
              device=device)
    assert acc.numpy()[0, ACC_INSIDE] == 0
    a, b = contour, np.roll(contour, -1, axis=0)
    mirrored = 0
    for i in np.nonzero(inside)[0]:
        ab = b - a
        t = np.clip(((x[i] - a) * ab).sum(1) / (ab * ab).sum(1), 0, 1)
        k = np.argmin(np.linalg.norm(x[i] - (a + t[:, None] * ab), axis=1))
        n = np.array([ab[k, 1], -ab[k, 0]]) / np.linalg.norm(ab[k])
        c = a[k] + t[k] * ab[k]
        q = x[i] + 2 * np.dot(c - x[i], n) * n
        if not MplPath(contour).contains_point(q):
            np.testing.assert_allclose(xo[i], q, atol=1e-12)
            mirrored += 1
        wall = edge_v[k] + (0.0, 0.013)
        rel, rel_out = u[i] - wall, uo[i] - wall
        vn = np.dot(rel, n)
        np.testing.assert_allclose(rel_out, rel - 2 * min(vn, 0.0) * n, atol=1e-12)
    assert mirrored > 0.8 * inside.sum()


def test_following_moves_the_state_by_whole_rows_and_classifies_the_rows_that_enter(device):
    """commit_fluid and commit_body with rows = 2 for the first creature and 0 for the
    second: node i takes node i + 2 nx's velocity, pressure and classification; the rows
    entering at the top start at rest and are classified against the contour."""
    nx = 20
    h = 0.01
    pts = _grid(nx, h / 2, 0.2 - h / 2)
    n = len(pts)
    rng = np.random.default_rng(2)
    u_next = rng.normal(size=(2, n, 2))
    p_next = rng.normal(size=(2, n))
    act_next = (rng.uniform(size=(2, n)) < 0.8).astype(np.int32)
    dist_next = rng.uniform(size=(2, n))
    rows = wp.array([2, 0], dtype=wp.int32, device=device)
    status = wp.zeros(2, dtype=wp.int32, device=device)
    u = wp.zeros((2, n), dtype=wp.vec2d, device=device)
    p = wp.zeros((2, n), dtype=wp.float64, device=device)
    wp.launch(K.commit_fluid, (2, n), [wp.array(u_next, dtype=wp.vec2d, device=device),
                                       wp.array(p_next, dtype=wp.float64, device=device),
                                       rows, nx, n, status, u, p], device=device)
    got_u, got_p = u.numpy(), p.numpy()
    np.testing.assert_array_equal(got_u[0, : n - 2 * nx], u_next[0, 2 * nx:])
    np.testing.assert_array_equal(got_p[0, : n - 2 * nx], p_next[0, 2 * nx:])
    assert not got_u[0, n - 2 * nx:].any() and not got_p[0, n - 2 * nx:].any()
    np.testing.assert_array_equal(got_u[1], u_next[1])
    # a box near the top, so the entering rows hold nodes under it
    square = np.array([[-0.02, -0.02], [0.02, -0.02], [0.02, 0.02], [-0.02, 0.02]])
    _, stroke, body = _bodies([square, square], device, 0.005, [(0.1, 0.2), (0.1, 0.2)])
    _, contour, box = _placed(stroke, body, 2, 4, device)
    active = wp.zeros((2, n), dtype=wp.int32, device=device)
    distance = wp.zeros((2, n), dtype=wp.float64, device=device)
    after = _presence(2, device, active=wp.array(act_next, dtype=wp.int32, device=device),
                      distance=wp.array(dist_next, dtype=wp.float64, device=device),
                      contour=contour)
    now = _presence(2, device, active=active, distance=distance)
    wp.launch(KM.commit_body, (2, n),
              [after, rows, nx, wp.array(pts, dtype=wp.vec2d, device=device), box,
               _params(h=h, margin=0.003, cutoff=1.0), status, now], device=device)
    a, d = active.numpy(), distance.numpy()
    np.testing.assert_array_equal(a[0, : n - 2 * nx], act_next[0, 2 * nx:])
    np.testing.assert_array_equal(d[1], dist_next[1])
    entering = pts[n - 2 * nx:] + (0.0, 2 * h)       # looked up where they were before the move
    c = square + (0.1, 0.2)
    ref = _segment_distance(entering, c, np.roll(c, -1, axis=0))
    inside = MplPath(c).contains_points(entering)
    np.testing.assert_allclose(d[0, n - 2 * nx:], ref, rtol=1e-12)
    np.testing.assert_array_equal(a[0, n - 2 * nx:], (~inside & (ref >= 0.003)).astype(int))
    assert inside.any()
