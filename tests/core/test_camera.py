"""Rooftop RGB-D camera: projection, rasterisation, occlusion, shading, noise (drdmp_core.sim)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from drdmp_core.sim._camera import (
    CameraParams,
    KinectNoiseParams,
    PinholeCamera,
    SceneParams,
    load_camera_params,
    look_at_rotation,
    rpy_to_rotation,
)

F = 262.5
# World-from-optical rotation of a camera looking straight down with image down = world -x,
# image right = world -y (derived by hand: z_opt = -z, y_opt = -x, x_opt = y_opt x z_opt = -y).
R_DOWN = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def down_camera(height=1.5, floor_z=None, **kw) -> PinholeCamera:
    scene = SceneParams(floor_z=floor_z, **kw.pop("scene", {}))
    p = CameraParams(
        width=320,
        height=240,
        fx=F,
        fy=F,
        cx=159.5,
        cy=119.5,
        position=[0.0, 0.0, height],
        rotation=R_DOWN,
        scene=scene,
        **kw,
    )
    return PinholeCamera(p)


def grid_mesh(sx, sy, nx, ny, z=0.0, centre=(0.0, 0.0)):
    """Flat sx x sy (m) rectangle at height z: an nx x ny vertex grid, 2 (nx-1)(ny-1) triangles."""
    xs = np.linspace(-sx / 2, sx / 2, nx) + centre[0]
    ys = np.linspace(-sy / 2, sy / 2, ny) + centre[1]
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    V = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, float(z))])
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    T = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return V, T


def centres_in(lo, hi):
    """Number of integer pixel centres in [lo, hi]."""
    return max(0, math.floor(hi) - math.ceil(lo) + 1)


def footprint(sx, sy, centre, depth, cx=159.5, cy=119.5):
    """Pixel index ranges (v, u) of an axis-aligned world rectangle seen by the down camera.

    u = cx + F * (-y) / depth, v = cy + F * (-x) / depth (hand-derived for R_DOWN).
    """
    x0, y0 = centre
    u_lo, u_hi = cx - F * (y0 + sy / 2) / depth, cx - F * (y0 - sy / 2) / depth
    v_lo, v_hi = cy - F * (x0 + sx / 2) / depth, cy - F * (x0 - sx / 2) / depth
    return (math.ceil(v_lo), math.floor(v_hi)), (math.ceil(u_lo), math.floor(u_hi))


def test_project_matches_hand_computed_pinhole():
    cam = down_camera(1.5)
    # (0.1, 0.2, 0) world -> optical (-0.2, -0.1, 1.5) -> u = 262.5 * -0.2 / 1.5 + 159.5 = 124.5,
    # v = 262.5 * -0.1 / 1.5 + 119.5 = 102.0; a point 0.3 m up: depth 1.2.
    uv, z = cam.project([[0.1, 0.2, 0.0], [0.0, 0.0, 0.3], [0.0, 0.0, 2.0]])
    np.testing.assert_allclose(uv[0], [124.5, 102.0], atol=1e-12)
    np.testing.assert_allclose(uv[1], [159.5, 119.5], atol=1e-12)
    np.testing.assert_allclose(z[:2], [1.5, 1.2], atol=1e-12)
    assert z[2] == pytest.approx(-0.5) and np.isnan(uv[2]).all()


def test_project_tilted_camera_matches_elementary_rotations():
    roll, pitch, yaw = math.pi - 0.25, 0.1, -math.pi / 2 + 0.3
    cr, sr, cp, sp, cy, sy = (
        math.cos(roll),
        math.sin(roll),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(yaw),
        math.sin(yaw),
    )
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    R = Rz @ Ry @ Rx
    t = np.array([0.2, -0.1, 1.4])
    p = CameraParams(fx=300.0, fy=280.0, cx=150.0, cy=110.0, position=t, rotation=R)
    cam = PinholeCamera(p)
    pts = np.array([[0.1, 0.2, 0.0], [-0.3, 0.4, 0.05], [0.25, -0.5, 0.2]])
    uv, z = cam.project(pts)
    for i, q in enumerate(pts):
        X, Y, Z = R.T @ (q - t)
        assert z[i] == pytest.approx(Z, abs=1e-12)
        assert uv[i, 0] == pytest.approx(300.0 * X / Z + 150.0, abs=1e-9)
        assert uv[i, 1] == pytest.approx(280.0 * Y / Z + 110.0, abs=1e-9)
    np.testing.assert_allclose(rpy_to_rotation([roll, pitch, yaw]), R, atol=1e-12)


def test_pose_conventions_agree():
    np.testing.assert_allclose(rpy_to_rotation([math.pi, 0.0, -math.pi / 2]), R_DOWN, atol=1e-12)
    np.testing.assert_allclose(look_at_rotation([0, 0, 1.5], [0, 0, 0]), R_DOWN, atol=1e-12)
    R = look_at_rotation([-0.4, 0.1, 1.3], [0.1, 0.0, 0.0], down=[-1, 0, 0])
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    # The optical axis points at the target: the target projects to the principal point.
    cam = PinholeCamera(CameraParams(position=[-0.4, 0.1, 1.3], rotation=R))
    uv, _ = cam.project([[0.1, 0.0, 0.0]])
    np.testing.assert_allclose(uv[0], [159.5, 119.5], atol=1e-9)


def test_default_config_sees_table_and_garment_area():
    p = load_camera_params()
    assert (p.width, p.height, p.fx, p.fy) == (320, 240, 262.5, 262.5)
    cam = PinholeCamera(p)
    for sx, sy, z in [(1.0, 1.2, 0.0), (1.0, 1.2, 0.15), (1.0, 1.4, 0.0)]:
        corners = [[sx / 2 * i, sy / 2 * j, z] for i in (-1, 1) for j in (-1, 1)]
        uv, depth = cam.project(corners)
        assert np.all(depth > p.min_range)
        assert np.all((uv >= -0.5) & (uv <= [p.width - 0.5, p.height - 0.5]))


def test_camera_info_fields():
    cam = down_camera(1.5)
    info = cam.camera_info()
    assert (info["width"], info["height"]) == (320, 240)
    assert info["distortion_model"] == "plumb_bob" and info["d"] == [0.0] * 5
    K = np.array(info["k"]).reshape(3, 3)
    np.testing.assert_array_equal(K, [[F, 0, 159.5], [0, F, 119.5], [0, 0, 1]])
    np.testing.assert_array_equal(cam.K, K)
    P = np.array(info["p"]).reshape(3, 4)
    np.testing.assert_array_equal(P[:, :3], K)
    np.testing.assert_array_equal(P[:, 3], 0.0)
    np.testing.assert_array_equal(np.array(info["r"]).reshape(3, 3), np.eye(3))
    assert info["header"]["frame_id"] == "camera_color_optical_frame"


def test_with_resolution_gives_kinect_full_intrinsics():
    p = CameraParams().with_resolution(640, 480)
    # The Kinect v1 at 640 x 480: f = 525, principal point (319.5, 239.5).
    assert (p.fx, p.fy, p.cx, p.cy) == (525.0, 525.0, 319.5, 239.5)
    with pytest.raises(ValueError, match="height"):
        CameraParams().with_resolution(640, 400)


def test_table_depth_equals_camera_height_and_area_is_analytic():
    Hc = 1.5
    cam = down_camera(Hc)
    rgb, depth = cam.render(np.zeros((0, 3)), np.zeros((0, 3), int), table=(0.9, 1.3))
    assert rgb.dtype == np.uint8 and rgb.shape == (240, 320, 3)
    assert depth.dtype == np.float32 and depth.shape == (240, 320)
    (v0, v1), (u0, u1) = footprint(0.9, 1.3, (0.0, 0.0), Hc)
    expected = np.zeros((240, 320), bool)
    expected[v0 : v1 + 1, u0 : u1 + 1] = True
    np.testing.assert_array_equal(depth > 0, expected)
    np.testing.assert_allclose(depth[expected], Hc, rtol=1e-7)
    # No floor: nothing off the table (no-return depth 0, dark background colour).
    assert np.all(depth[~expected] == 0.0)
    np.testing.assert_array_equal(
        rgb[~expected], np.broadcast_to((45, 45, 50), (np.sum(~expected), 3))
    )
    np.testing.assert_array_equal(rgb[expected][0], (205, 195, 175))


def test_floor_depth_and_range_limits():
    cam = down_camera(1.5, floor_z=-0.75)
    _, depth = cam.render(np.zeros((0, 3)), np.zeros((0, 3), int), table=(0.9, 1.3))
    (v0, _), (u0, _) = footprint(0.9, 1.3, (0.0, 0.0), 1.5)
    assert depth[0, 0] == pytest.approx(2.25) and depth[v0, u0] == pytest.approx(1.5)
    short = down_camera(1.5, floor_z=-0.75, max_range=2.0)
    _, depth = short.render(np.zeros((0, 3)), np.zeros((0, 3), int), table=(0.9, 1.3))
    assert depth[0, 0] == 0.0 and depth[v0, u0] == pytest.approx(1.5)


def test_flat_rectangle_pixel_area_and_depth():
    Hc, h = 1.5, 0.1
    sx, sy, c = 0.3, 0.44, (0.05, -0.03)
    cam = down_camera(Hc)
    V, T = grid_mesh(sx, sy, 7, 9, z=h, centre=c)
    rgb, depth = cam.render(V, T, table=(0.9, 1.3))
    (v0, v1), (u0, u1) = footprint(sx, sy, c, Hc - h)
    n_exp = (v1 - v0 + 1) * (u1 - u0 + 1)
    garment = rgb[..., 2] > rgb[..., 0] + 50
    assert garment.sum() == n_exp
    assert garment[v0 : v1 + 1, u0 : u1 + 1].all()
    np.testing.assert_allclose(depth[garment], Hc - h, rtol=1e-6)
    # Analytic area f^2 sx sy / z^2 agrees with the pixel count to within the perimeter.
    area = F**2 * sx * sy / (Hc - h) ** 2
    assert abs(garment.sum() - area) < F * (sx + sy) / (Hc - h)


def test_stacked_rectangles_upper_occludes_lower_in_any_order():
    Hc = 1.5
    cam = down_camera(Hc)
    lo = grid_mesh(0.4, 0.5, 5, 6, z=0.02)
    up = grid_mesh(0.2, 0.3, 4, 4, z=0.12, centre=(0.05, 0.06))
    (uv0, uv1), (uu0, uu1) = footprint(0.2, 0.3, (0.05, 0.06), Hc - 0.12)
    (lv0, lv1), (lu0, lu1) = footprint(0.4, 0.5, (0.0, 0.0), Hc - 0.02)
    upper = np.zeros((240, 320), bool)
    upper[uv0 : uv1 + 1, uu0 : uu1 + 1] = True
    lower = np.zeros((240, 320), bool)
    lower[lv0 : lv1 + 1, lu0 : lu1 + 1] = True
    outs = []
    for first, second in [(lo, up), (up, lo)]:
        V = np.vstack([first[0], second[0]])
        T = np.vstack([first[1], second[1] + len(first[0])])
        rgb, depth = cam.render(V, T, table=(0.9, 1.3))
        np.testing.assert_allclose(depth[upper], Hc - 0.12, rtol=1e-6)
        np.testing.assert_allclose(depth[lower & ~upper], Hc - 0.02, rtol=1e-6)
        outs.append((rgb, depth))
    np.testing.assert_array_equal(outs[0][1], outs[1][1])
    np.testing.assert_array_equal(outs[0][0], outs[1][0])


def test_table_occludes_garment_below_it():
    cam = down_camera(1.5)
    V, T = grid_mesh(0.3, 0.3, 3, 3, z=-0.05)
    rgb, depth = cam.render(V, T, table=(0.9, 1.3))
    assert not np.any(rgb[..., 2] > rgb[..., 0] + 50)
    assert depth.max() == pytest.approx(1.5)
    # Without the table it is seen, 1.55 m away.
    _, depth = cam.render(V, T, table=None)
    assert depth.max() == pytest.approx(1.55)


def test_tilted_camera_table_pixels_back_project_onto_table():
    t = np.array([-0.35, 0.15, 1.35])
    R = look_at_rotation(t, [0.1, 0.0, 0.0])
    cam = PinholeCamera(CameraParams(position=t, rotation=R, scene=SceneParams(floor_z=-0.75)))
    rgb, depth = cam.render(np.zeros((0, 3)), np.zeros((0, 3), int), table=(1.0, 1.4))
    table = np.all(rgb == (205, 195, 175), axis=-1)
    assert 0.2 < table.mean() < 1.0
    v, u = np.nonzero(table)
    z = depth[v, u].astype(np.float64)
    ray = np.stack([(u - 159.5) / F, (v - 119.5) / F, np.ones_like(z)], axis=1)
    pw = t + (z[:, None] * ray) @ R.T
    np.testing.assert_allclose(pw[:, 2], 0.0, atol=2e-6)
    assert np.all(np.abs(pw[:, 0]) <= 0.5 + 1e-6) and np.all(np.abs(pw[:, 1]) <= 0.7 + 1e-6)
    v, u = np.nonzero(~table)
    z = depth[v, u].astype(np.float64)
    ray = np.stack([(u - 159.5) / F, (v - 119.5) / F, np.ones_like(z)], axis=1)
    np.testing.assert_allclose((t + (z[:, None] * ray) @ R.T)[:, 2], -0.75, atol=5e-6)


def test_lambert_shading_of_tilted_patch():
    # Light straight from above, no ambient: intensity = |cos(tilt)|.
    cam = down_camera(1.5, scene={"light_direction": [0, 0, 1], "ambient": 0.0})
    flat = grid_mesh(0.2, 0.2, 2, 2, z=0.01, centre=(0.0, -0.25))
    tilt = math.radians(60)
    Vt, Tt = grid_mesh(0.2, 0.2, 2, 2, z=0.0, centre=(0.0, 0.0))
    Vt = Vt.copy()
    Vt[:, 2] = 0.1 + Vt[:, 0] * math.tan(tilt)  # rotated about the y axis by 60 deg
    V = np.vstack([flat[0], Vt])
    T = np.vstack([flat[1], Tt + 4])
    rgb, _ = cam.render(V, T, table=None)
    uv_f, _ = cam.project([[0.0, -0.25, 0.01]])
    uv_t, _ = cam.project([[0.0, 0.0, 0.1]])
    pf = rgb[round(uv_f[0, 1]), round(uv_f[0, 0])]
    pt = rgb[round(uv_t[0, 1]), round(uv_t[0, 0])]
    np.testing.assert_array_equal(pf, (30, 60, 200))
    np.testing.assert_array_equal(pt, np.rint(np.array([30, 60, 200]) * 0.5))
    # Both faces are lit alike: flipping the triangles' orientation changes nothing.
    rgb2, _ = cam.render(V, T[:, ::-1], table=None)
    np.testing.assert_array_equal(rgb, rgb2)


def _noise_camera(**noise):
    base = {"edge_dropout_prob": 0.0, "quant_step": 0.0}
    base.update(noise)
    return down_camera(1.5, noise=KinectNoiseParams(**base))


def test_noise_is_seeded_and_has_configured_std():
    cam = _noise_camera()
    empty = (np.zeros((0, 3)), np.zeros((0, 3), int))
    r1, d1 = cam.render(*empty, table=(0.9, 1.3), rng=np.random.default_rng(7), noise=True)
    r2, d2 = cam.render(*empty, table=(0.9, 1.3), rng=np.random.default_rng(7), noise=True)
    r3, d3 = cam.render(*empty, table=(0.9, 1.3), rng=np.random.default_rng(8), noise=True)
    np.testing.assert_array_equal(d1, d2)
    np.testing.assert_array_equal(r1, r2)
    assert np.any(d1 != d3) and np.any(r1 != r3)
    (v0, v1), (u0, u1) = footprint(0.9, 1.3, (0.0, 0.0), 1.5)
    err = d1[v0 + 2 : v1 - 1, u0 + 2 : u1 - 1].astype(np.float64) - 1.5
    sigma = 0.0012 + 0.0019 * (1.5 - 0.4) ** 2  # Nguyen et al. 2012 at 1.5 m
    assert abs(err.mean()) < 4 * sigma / math.sqrt(err.size)
    assert err.std() == pytest.approx(sigma, rel=0.05)
    col = r1[v0 + 2 : v1 - 1, u0 + 2 : u1 - 1].astype(np.float64) - (205, 195, 175)
    assert col.std() == pytest.approx(math.hypot(2.0, math.sqrt(1 / 12)), rel=0.05)
    # Off the table (no floor) there is still no return.
    assert np.all(d1[:, : u0 - 1] == 0.0)


def test_disparity_quantisation_and_edge_dropouts():
    cam = _noise_camera(sigma_a=0.0, sigma_b=0.0, quant_step=0.125, edge_dropout_prob=1.0)
    empty = (np.zeros((0, 3)), np.zeros((0, 3), int))
    _, d = cam.render(*empty, table=(0.9, 1.3), rng=np.random.default_rng(0), noise=True)
    (v0, v1), (u0, u1) = footprint(0.9, 1.3, (0.0, 0.0), 1.5)
    inner = d[v0 + 1 : v1, u0 + 1 : u1].astype(np.float64)
    k = 43.5 / inner / 0.125  # disparity in quantisation steps: an integer
    np.testing.assert_allclose(k, np.rint(k), atol=1e-3)
    # The nearest level to 1.5 m: 43.5 / (0.125 * round(43.5 / 1.5 / 0.125)).
    np.testing.assert_allclose(inner, 43.5 / (0.125 * round(43.5 / 1.5 / 0.125)), rtol=1e-6)
    # The table border (next to "no surface") drops out entirely.
    assert np.all(d[v0, u0 : u1 + 1] == 0.0) and np.all(d[v0 : v1 + 1, u1] == 0.0)


@pytest.mark.parametrize(
    "vertices, triangles, kwargs, match",
    [
        (np.zeros((4, 2)), np.array([[0, 1, 2]]), {}, "vertices"),
        (np.array([[0, 0, np.nan]] * 3), np.array([[0, 1, 2]]), {}, "vertices"),
        (np.zeros((3, 3)), np.array([[0.0, 1.0, 2.0]]), {}, "triangles"),
        (np.zeros((3, 3)), np.array([[0, 1, 3]]), {}, "triangles"),
        (np.zeros((3, 3)), np.array([0, 1, 2]), {}, "triangles"),
        (np.zeros((3, 3)), np.array([[0, 1, 2]]), {"table": (1.0, -1.0)}, "table"),
        (np.zeros((3, 3)), np.array([[0, 1, 2]]), {"noise": True}, "rng"),
    ],
)
def test_render_rejects_bad_inputs(vertices, triangles, kwargs, match):
    with pytest.raises(ValueError, match=match):
        down_camera().render(vertices, triangles, **kwargs)


def test_params_validation(tmp_path):
    with pytest.raises(ValueError, match="width"):
        CameraParams(width=0)
    with pytest.raises(ValueError, match="fx"):
        CameraParams(fx=-1.0)
    with pytest.raises(ValueError, match="rotation"):
        CameraParams(rotation=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="max_range"):
        CameraParams(min_range=2.0, max_range=1.0)
    with pytest.raises(ValueError, match="edge_dropout_prob"):
        KinectNoiseParams(edge_dropout_prob=1.5)
    with pytest.raises(ValueError, match="garment_rgb"):
        SceneParams(garment_rgb=(0, 0, 300))
    with pytest.raises(ValueError, match="params"):
        PinholeCamera({"width": 320})
    bad = {
        "unknown": "camera:\n  widht: 320\n",
        "two poses": "camera:\n  pose: {rpy: [0, 0, 0], rotation: [[1,0,0],[0,1,0],[0,0,1]]}\n",
        "noise key": "camera:\n  noise: {sigma: 0.1}\n",
        "no camera": "cam: {}\n",
    }
    for name, text in bad.items():
        f = tmp_path / f"{name.replace(' ', '_')}.yaml"
        f.write_text(text)
        with pytest.raises(ValueError):
            load_camera_params(f)
    with pytest.raises(ValueError, match="path"):
        load_camera_params(tmp_path / "missing.yaml")
    f = tmp_path / "rpy.yaml"
    f.write_text(
        "camera:\n  width: 160\n  height: 120\n  pose:\n    position: [0, 0, 1.2]\n"
        "    rpy: [3.141592653589793, 0.0, -1.5707963267948966]\n"
    )
    p = load_camera_params(f)
    assert (p.width, p.height) == (160, 120)
    np.testing.assert_allclose(p.rotation, R_DOWN, atol=1e-12)
    assert replace(p, width=200).width == 200


def test_config_file_matches_dataclass_defaults():
    # CameraParams() is the fallback when the repository's config/ is not available.
    f, d = load_camera_params(), CameraParams()
    for name in ("width", "height", "fx", "fy", "cx", "cy", "frame_id", "min_range", "max_range"):
        assert getattr(f, name) == getattr(d, name), name
    np.testing.assert_allclose(f.position, d.position, atol=1e-12)
    np.testing.assert_allclose(f.rotation, d.rotation, atol=1e-12)
    assert f.noise == d.noise
    assert f.scene.floor_z == d.scene.floor_z and f.scene.ambient == d.scene.ambient
    np.testing.assert_allclose(f.scene.light_direction, d.scene.light_direction)
    assert (f.scene.table_rgb, f.scene.floor_rgb, f.scene.garment_rgb) == (
        d.scene.table_rgb,
        d.scene.floor_rgb,
        d.scene.garment_rgb,
    )
