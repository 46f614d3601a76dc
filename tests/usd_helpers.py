"""Small .usda stages for the loader tests, written as text so each test shows exactly what it loads."""

from __future__ import annotations

from pathlib import Path

HEADER = """#usda 1.0
(
    upAxis = "{up}"
    metersPerUnit = {mpu}
    {extra}
)
"""

CAMERA = """
def Camera "Cam"
{
    float focalLength = 50
    float horizontalAperture = 36
    float verticalAperture = 24
    float2 clippingRange = (0.1, 100)
    double3 xformOp:translate = (0, 0, 10)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""

LIGHT = """
def SphereLight "Key"
{
    float inputs:radius = 0.1
    float inputs:intensity = 10
    double3 xformOp:translate = (0, 5, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""

TRIANGLE = """
def Mesh "Tri"
{
    int[] faceVertexCounts = [3]
    int[] faceVertexIndices = [0, 1, 2]
    point3f[] points = [(0, 0, 0), (1, 0, 0), (0, 1, 0)]
    uniform token subdivisionScheme = "none"
}
"""


def write_stage(tmp_path: Path, body: str, *, name: str = "stage", up: str = "Y", mpu: float = 1.0, extra: str = "",
                camera: bool = True, light: bool = True) -> Path:
    """Write ``body`` (prim definitions) into ``tmp_path/<name>.usda`` with a camera and a light by default."""
    text = HEADER.format(up=up, mpu=mpu, extra=extra) + (CAMERA if camera else "") + (LIGHT if light else "") + body
    path = tmp_path / f"{name}.usda"
    path.write_text(text)
    return path


def mesh(name: str, points, counts, indices, extra: str = "", orientation: str | None = None) -> str:
    pts = ", ".join(f"({x}, {y}, {z})" for x, y, z in points)
    orient = f'    uniform token orientation = "{orientation}"\n' if orientation else ""
    return f"""
def Mesh "{name}"
{{
    int[] faceVertexCounts = [{", ".join(map(str, counts))}]
    int[] faceVertexIndices = [{", ".join(map(str, indices))}]
    point3f[] points = [{pts}]
    uniform token subdivisionScheme = "none"
{orient}{extra}
}}
"""
