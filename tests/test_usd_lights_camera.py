"""USD loader: light radiometry (exposure, normalize, sizes) and camera selection / field of view."""

from __future__ import annotations

import math

import numpy as np
import pytest
from PIL import Image

from rtcompare.scene import DiskLight, DistantLight, DomeLight, RectLight, SphereLight
from rtcompare.scene.usd import load_scene

from usd_helpers import TRIANGLE, write_stage


def _light(scene, name):
    return next(l for l in scene.lights if l.name == name)


def _load(tmp_path, body, **kw):
    # The loader's own lights and camera, without the evaluation rig (tests/test_rig.py).
    return load_scene(write_stage(tmp_path, TRIANGLE + body, **kw), rig="none")


# --------------------------------------------------------------------------- lights


def test_sphere_light_radiance_is_color_intensity_exposure(tmp_path):
    body = """
def SphereLight "L"
{
    color3f inputs:color = (1, 0.5, 0.25)
    float inputs:intensity = 3
    float inputs:exposure = 2
    float inputs:radius = 0.2
    bool treatAsPoint = 1
    double3 xformOp:translate = (1, 2, 3)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""
    l = _light(_load(tmp_path, body, light=False), "/L")
    assert isinstance(l, SphereLight)
    assert l.radiance == pytest.approx((12, 6, 3))
    assert l.radius == pytest.approx(0.2) and l.position == pytest.approx((1, 2, 3))
    assert l.treat_as_point


def test_normalized_sphere_light_divides_by_world_area(tmp_path):
    body = """
def SphereLight "L"
{
    float inputs:intensity = 100
    float inputs:radius = 0.25
    bool inputs:normalize = 1
    float3 xformOp:scale = (2, 2, 2)
    uniform token[] xformOpOrder = ["xformOp:scale"]
}
"""
    l = _light(_load(tmp_path, body, light=False), "/L")
    assert l.radius == pytest.approx(0.5)
    assert l.radiance[0] == pytest.approx(100 / (4 * math.pi * 0.25))


def test_light_fallbacks(tmp_path):
    body = """
def SphereLight "S"
{
}
def DistantLight "D"
{
}
"""
    scene = _load(tmp_path, body, light=False)
    s, d = _light(scene, "/S"), _light(scene, "/D")
    assert s.radius == pytest.approx(0.5) and s.radiance == pytest.approx((1, 1, 1))
    assert d.angle == pytest.approx(0.53)
    # DistantLight fallback intensity 50000, un-normalized: E = L·π·sin²(θ/2).
    assert d.irradiance[0] == pytest.approx(50000 * math.pi * math.sin(math.radians(0.53) / 2) ** 2)
    assert d.direction == pytest.approx((0, 0, -1))


@pytest.mark.parametrize("normalize", [False, True])
def test_distant_light_irradiance_and_direction(tmp_path, normalize):
    body = f"""
def DistantLight "Sun"
{{
    float inputs:angle = 2
    float inputs:intensity = 1000
    float inputs:exposure = -1
    bool inputs:normalize = {int(normalize)}
    float3 xformOp:rotateXYZ = (-90, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:rotateXYZ"]
}}
"""
    l = _light(_load(tmp_path, body, light=False), "/Sun")
    assert isinstance(l, DistantLight) and l.angle == pytest.approx(2)
    # Local -Z rotated -90° about X points down.
    assert l.direction == pytest.approx((0, -1, 0), abs=1e-6)
    L = 1000 * 0.5
    expect = L if normalize else L * math.pi * math.sin(math.radians(1)) ** 2
    assert l.irradiance[0] == pytest.approx(expect)
    assert l.radiance[0] == pytest.approx(expect / (math.pi * math.sin(math.radians(1)) ** 2))


def test_disk_and_rect_lights_sizes_and_normalize(tmp_path):
    body = """
def DiskLight "Disk"
{
    float inputs:radius = 0.5
    float inputs:intensity = 10
    bool inputs:normalize = 1
    double3 xformOp:translate = (0, 3, 0)
    float3 xformOp:rotateXYZ = (-90, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateXYZ"]
}
def RectLight "Rect"
{
    float inputs:width = 2
    float inputs:height = 0.5
    float inputs:intensity = 8
    bool inputs:normalize = 1
    float3 xformOp:scale = (1, 2, 1)
    uniform token[] xformOpOrder = ["xformOp:scale"]
}
def RectLight "RectPlain"
{
    float inputs:intensity = 8
}
"""
    scene = _load(tmp_path, body, light=False)
    disk, rect, plain = _light(scene, "/Disk"), _light(scene, "/Rect"), _light(scene, "/RectPlain")
    assert isinstance(disk, DiskLight) and disk.radius == pytest.approx(0.5)
    assert disk.normal == pytest.approx((0, -1, 0), abs=1e-6) and disk.position == pytest.approx((0, 3, 0))
    assert disk.radiance[0] == pytest.approx(10 / (math.pi * 0.25))
    assert isinstance(rect, RectLight) and rect.area == pytest.approx(2 * 1.0)
    assert rect.radiance[0] == pytest.approx(8 / 2.0)
    assert np.allclose(rect.normal, (0, 0, -1))
    assert plain.radiance == pytest.approx((8, 8, 8)) and plain.area == pytest.approx(1.0)


def test_color_temperature_multiplies_the_color(tmp_path):
    from pxr import UsdLux

    body = """
def SphereLight "Warm"
{
    bool inputs:enableColorTemperature = 1
    float inputs:colorTemperature = 3000
    float inputs:intensity = 2
}
"""
    l = _light(_load(tmp_path, body, light=False), "/Warm")
    expect = 2 * np.asarray(UsdLux.BlackbodyTemperatureAsRgb(3000))
    assert np.allclose(l.radiance, expect)
    assert l.radiance[0] > l.radiance[2]


def test_dome_light_color_and_latlong_texture(tmp_path):
    img = np.zeros((4, 8, 3), np.uint8)
    img[:2] = 255  # white upper hemisphere, black lower
    Image.fromarray(img).save(tmp_path / "sky.png")
    body = """
def DomeLight "Sky"
{
    color3f inputs:color = (0.5, 0.5, 1)
    float inputs:intensity = 2
    asset inputs:texture:file = @./sky.png@
    token inputs:texture:format = "latlong"
}
def DomeLight "Second"
{
}
"""
    scene = _load(tmp_path, body, light=False)
    dome = scene.dome
    assert isinstance(dome, DomeLight) and dome.name == "/Sky"
    assert dome.radiance == pytest.approx((1, 1, 2))
    assert dome.texture is not None and dome.texture.shape == (4, 8, 3)
    # Half the sphere white: the solid-angle average is half the radiance.
    assert np.allclose(dome.average_radiance, [0.5, 0.5, 1.0], atol=1e-6)
    assert sum(isinstance(l, DomeLight) for l in scene.lights) == 1
    assert any("DomeLights" in w for w in scene.warnings)


def test_dome_light_missing_texture_warns(tmp_path):
    body = """
def DomeLight "Sky"
{
    asset inputs:texture:file = @./missing.hdr@
}
"""
    scene = _load(tmp_path, body, light=False)
    assert scene.dome.texture is None
    assert any("missing.hdr" in w for w in scene.warnings)


def test_unknown_light_types_warn_and_are_skipped(tmp_path):
    body = """
def CylinderLight "Tube"
{
}
"""
    scene = _load(tmp_path, body, light=False)
    assert not any(l.name == "/Tube" for l in scene.lights)
    assert any("/Tube" in w and "unsupported light type" in w for w in scene.warnings)


def test_shaping_cone_warns(tmp_path):
    body = """
def SphereLight "Spot" (prepend apiSchemas = ["ShapingAPI"])
{
    float inputs:shaping:cone:angle = 30
}
"""
    scene = _load(tmp_path, body, light=False)
    assert any("/Spot" in w and "shaping" in w for w in scene.warnings)


def test_invisible_lights_are_skipped(tmp_path):
    body = """
def SphereLight "Off"
{
    token visibility = "invisible"
}
"""
    scene = _load(tmp_path, body)
    assert [l.name for l in scene.lights] == ["/Key"]


# --------------------------------------------------------------------------- camera


def test_camera_fov_from_focal_length_and_aperture(tmp_path):
    scene = _load(tmp_path, "")
    c = scene.camera
    assert c.name == "/Cam"
    assert c.horizontal_fov == pytest.approx(math.degrees(2 * math.atan(18 / 50)))
    assert c.vertical_fov == pytest.approx(math.degrees(2 * math.atan(12 / 50)))
    assert (c.near, c.far) == pytest.approx((0.1, 100))
    assert c.position == pytest.approx((0, 0, 10)) and c.forward == pytest.approx((0, 0, -1))
    assert c.exposure == 0.0


def test_camera_fallback_apertures_and_exposure(tmp_path):
    body = """
def Camera "Plain"
{
    float exposure = 1.5
}
"""
    c = _load(tmp_path, body, camera=False).camera
    assert c.horizontal_fov == pytest.approx(math.degrees(2 * math.atan(20.955 / 2 / 50)))
    assert c.vertical_fov == pytest.approx(math.degrees(2 * math.atan(15.2908 / 2 / 50)))
    assert c.exposure == 1.5


def test_bound_camera_wins_over_the_first(tmp_path):
    body = """
def Camera "Second"
{
    float focalLength = 20
    double3 xformOp:translate = (0, 1, 5)
    float3 xformOp:rotateXYZ = (-30, 0, 0)
    float3 xformOp:scale = (3, 3, 3)
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateXYZ", "xformOp:scale"]
}
"""
    extra = 'customLayerData = { dictionary cameraSettings = { string boundCamera = "/Second" } }'
    c = _load(tmp_path, body, extra=extra).camera
    assert c.name == "/Second"
    assert c.position == pytest.approx((0, 1, 5))
    # The camera's scale is dropped (a rigid world_from_camera) ...
    assert np.allclose(c.world_from_camera[:3, :3].T @ c.world_from_camera[:3, :3], np.eye(3), atol=1e-9)
    # ... and its direction kept: rotated -30° about X looks down.
    assert c.forward == pytest.approx((0, -math.sin(math.radians(30)), -math.cos(math.radians(30))), abs=1e-6)


def test_bad_bound_camera_warns_and_uses_the_first(tmp_path):
    extra = 'customLayerData = { dictionary cameraSettings = { string boundCamera = "/Nope" } }'
    scene = _load(tmp_path, "", extra=extra)
    assert scene.camera.name == "/Cam"
    assert any("/Nope" in w for w in scene.warnings)


def test_no_camera_frames_the_scene_and_warns(tmp_path):
    scene = _load(tmp_path, "", camera=False)
    c = scene.camera
    assert c.name == "<framing>"
    assert any("no camera" in w for w in scene.warnings)
    # Every corner of the bounds projects inside the square image and between the clip planes.
    view, proj = c.view_matrix(), c.projection_matrix(64, 64)
    lo, hi = scene.bounds
    for corner in np.array(np.meshgrid(*zip(lo, hi))).T.reshape(-1, 3):
        clip = proj @ view @ np.append(corner, 1.0)
        ndc = clip[:3] / clip[3]
        assert (np.abs(ndc) <= 1.0).all()


def test_unnormalized_delta_sun_reads_intensity_as_irradiance(tmp_path):
    body = """
def DistantLight "Delta"
{
    float inputs:angle = 0
    float inputs:intensity = 3
}
"""
    scene = _load(tmp_path, body, light=False)
    sun = _light(scene, "/Delta")
    assert sun.irradiance == pytest.approx((3, 3, 3)) and np.isinf(sun.radiance).all()
    assert any("/Delta" in w and "angle 0" in w for w in scene.warnings)


def test_photographic_exposure_attributes_warn(tmp_path):
    body = """
def Camera "Photo"
{
    float exposure:iso = 400
}
"""
    scene = _load(tmp_path, body, camera=False)
    assert scene.camera.exposure == 0.0
    assert any("exposure:iso" in w for w in scene.warnings)


@pytest.mark.parametrize("up, kind, pole, world_pole", [
    ("Y", "DomeLight", None, (0, 1, 0)),
    ("Z", "DomeLight", None, (0, 0, -1)),  # legacy dome on a Z-up stage: the pole is the stage +Y, world -Z
    ("Z", "DomeLight_1", None, (0, 1, 0)),  # poleAxis "scene" follows the stage's up axis
    ("Z", "DomeLight_1", "Z", (0, 1, 0)),
    ("Z", "DomeLight_1", "Y", (0, 0, -1)),
    ("Y", "DomeLight_1", "scene", (0, 1, 0)),
])
def test_dome_light_pole_axis(tmp_path, up, kind, pole, world_pole):
    """DomeLight_1.poleAxis: which light-space axis the latlong map's pole is."""
    attr = f'\n    uniform token poleAxis = "{pole}"' if pole else ""
    body = f'def {kind} "Sky"\n{{\n    float inputs:intensity = 1{attr}\n}}\n'
    scene = _load(tmp_path, body, up=up)
    [dome] = [l for l in scene.lights if type(l).__name__ == "DomeLight"]
    got = np.asarray(dome.world_from_light)[:3, :3] @ np.array([0.0, 1.0, 0.0])
    assert np.allclose(got, world_pole, atol=1e-9), got
