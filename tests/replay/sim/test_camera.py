"""The camera's auto exposure and auto white balance: they adapt, with a delay, and make grey-world's errors."""

from __future__ import annotations

import numpy as np
import pytest

from agent.rover import T_world_body_from_pose
from replay.sim.camera import CameraResponse, ExposureState, camera_response
from replay.sim.lighting import kelvin_to_rgb, lighting_preset, shade_world


def _scene(shape=(48, 64), rgb=(0.3, 0.3, 0.3), seed=0):
    rng = np.random.default_rng(seed)
    img = np.empty(shape + (3,), np.float32)
    img[:] = np.asarray(rgb, np.float32)
    img *= (1 + 0.2 * rng.standard_normal(shape)).astype(np.float32)[..., None]
    return np.maximum(img, 0)


def _luma(img):
    return float(np.mean(img @ np.array([0.2126, 0.7152, 0.0722])))


def test_auto_exposure_meters_toward_its_target_and_fixed_does_not():
    r = CameraResponse()
    for scale in (0.05, 0.3, 1.5):
        st = ExposureState(r, 0.9, (48, 64))
        out = st.expose(_scene(rgb=(scale,) * 3), 0.0)
        assert _luma(out) == pytest.approx(r.ae_target, rel=0.15)
    fixed = ExposureState(camera_response("fixed"), 0.9, (48, 64))
    dark = fixed.expose(_scene(rgb=(0.05,) * 3), 0.0)
    assert fixed.exposure == pytest.approx(0.9) and _luma(dark) < 0.06
    np.testing.assert_array_equal(fixed.wb, 1.0)


def test_auto_exposure_adapts_with_its_time_constant_and_clips():
    r = CameraResponse(auto_white_balance=False)
    st = ExposureState(r, 0.9, (48, 64))
    st.expose(_scene(rgb=(0.2,) * 3), 0.0)
    ev0 = st.ev
    step = st.expose(_scene(rgb=(1.6,) * 3), 2.0)  # 3 EV brighter: this frame is still exposed for the old scene
    assert st.ev == pytest.approx(ev0, abs=1e-9)
    assert step.max() == 1.0 and np.mean(step >= 1.0) > 0.2  # over-exposed: the sensor clips
    out = st.expose(_scene(rgb=(1.6,) * 3), 2.5)  # 0.5 s later the loop has come 1 - exp(-0.5) of the way
    want = ev0 - 3.0
    assert st.ev - ev0 == pytest.approx((1 - np.exp(-0.5 / r.ae_time_constant_s)) * (want - ev0), rel=0.15)
    assert np.mean(out >= 1.0) < np.mean(step >= 1.0)


def test_grey_world_neutralises_the_illuminant_but_not_the_scene_colour():
    r = CameraResponse(auto_exposure=False)
    warm = kelvin_to_rgb(3500.0)
    st = ExposureState(r, 1.0, (48, 64))
    out = st.expose(_scene(rgb=0.3 * warm), 0.0)  # a grey scene under a warm light comes out grey
    m = out.reshape(-1, 3).mean(axis=0)
    assert np.ptp(m) / m.mean() < 0.02
    # a frame of orange rock under white light is pulled toward grey (grey world's typical error)
    orange = np.array([0.52, 0.35, 0.21], np.float32)
    st = ExposureState(r, 1.0, (48, 64))
    out = st.expose(_scene(rgb=orange), 0.0)
    m = out.reshape(-1, 3).mean(axis=0)
    assert m[0] / m[2] < 0.6 * orange[0] / orange[2]
    # the gains stay within those of the black bodies it searches
    assert 0.3 < st.wb[0] < 3.0 and 0.3 < st.wb[2] < 3.0


def test_camera_modes_and_bad_mode():
    assert camera_response("auto").mode == "auto" and camera_response("fixed").mode == "fixed"
    assert camera_response("auto", auto_white_balance=False).mode == "auto-exposure"
    r = CameraResponse(ae_target=0.2)
    assert CameraResponse.from_dict(r.to_dict()) == r
    with pytest.raises(ValueError, match="camera .* must be one of auto, fixed"):
        camera_response("manual")


def test_auto_camera_evens_out_the_skies(small_scene):
    """Overcast and sun differ in brightness and colour far less through the auto camera than the fixed one."""
    from replay.sim.render import Renderer
    from replay.sim.textures import albedo_grid, material_library

    world, camera, _ = small_scene
    albedo = albedo_grid(world.class_map, world.resolution_m, np.random.default_rng(1))
    T = T_world_body_from_pose(1.0, 0.0, float(world.height_at(1.0, 0.0)), 0.0, 0.0, 0.0)
    stats = {}
    for mode in ("fixed", "auto"):
        for sky in ("overcast", "sun"):
            light = lighting_preset(sky)
            irr = shade_world(world.height_m, world.normals(), world.resolution_m, light)
            rend = Renderer(world, albedo, irr, material_library(), light, camera, cast_stride=1, max_range_m=12.0,
                            response=camera_response(mode))
            f = rend.render(T, np.random.default_rng(0), 0.0)
            ground = f.colour_rgb[f.labels != 255].astype(float)
            stats[mode, sky] = ground.mean(axis=0)
    shift = {m: np.abs(stats[m, "overcast"] - stats[m, "sun"]).max() for m in ("fixed", "auto")}
    assert shift["auto"] < 0.6 * shift["fixed"]
