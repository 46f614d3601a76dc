"""MaterialX looks: ``.mtlx`` documents referenced by a stage, read with the ``materialx`` package.

usd-core has no MaterialX file-format plugin, so a stage that references a ``.mtlx``
document (``prepend references = @looks.mtlx@</MaterialX/Materials>``, as USD's usdMtlx
lays it out: materials at ``/MaterialX/Materials/<name>``) composes without those prims,
and its meshes' bindings point at nothing. The loader then asks this module:
:func:`find_documents` lists which prim of the stage stands for which document path, and
:func:`material_inputs` converts one ``surfacematerial`` of a document into the keyword
arguments of :class:`~rtcompare.scene.model.Material`.

Supported surface shaders and how they map
-----------------------------------------
``standard_surface``
    diffuse = ``base`` × ``base_color``, tinted by the coat (``mix(1, coat_color, coat)``:
    the coat filters what lies under it); ``metalness``; ``specular_roughness``;
    ``specular_IOR`` → ior; ``opacity`` (mean of its channels); emission =
    ``emission`` × ``emission_color``; ``normal`` through a ``normalmap`` node.
``open_pbr_surface``
    ``base_weight`` × ``base_color``, ``base_metalness``, ``specular_roughness``,
    ``specular_ior``, ``geometry_opacity``, ``emission_luminance`` × ``emission_color``
    (luminance in nits, taken as radiance), ``geometry_normal``.
``UsdPreviewSurface``
    The same inputs as in USD (``diffuseColor``, ``metallic``, ``roughness``, ...).

An input is a constant or an ``image`` / ``tiledimage`` node (``uvtiling`` and
``uvoffset`` become the texture's ``st`` transform), possibly through a ``nodegraph``
output; the base colour may also be a ``geompropvalue`` (the primvar it names becomes
per-vertex colour, :attr:`~rtcompare.scene.model.Mesh.colors`, and the material's own
factor white). Anything else that is authored (another node, a coat's own specular, sheen,
subsurface, ...) is one warning per input, naming the material and the input.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any, Callable

import numpy as np

#: (material field, MaterialX input, default) per supported shader; the value of an input
#: that is not authored is the default of the node definition, as MaterialX specifies.
_STANDARD_SURFACE = {"base": 1.0, "base_color": (0.8, 0.8, 0.8), "metalness": 0.0, "specular_roughness": 0.2,
                     "specular_IOR": 1.5, "opacity": (1.0, 1.0, 1.0), "emission": 0.0, "emission_color": (1.0, 1.0, 1.0),
                     "coat": 0.0, "coat_color": (1.0, 1.0, 1.0)}
_OPEN_PBR = {"base_weight": 1.0, "base_color": (0.8, 0.8, 0.8), "base_metalness": 0.0, "specular_roughness": 0.3,
             "specular_ior": 1.5, "geometry_opacity": 1.0, "emission_luminance": 0.0, "emission_color": (1.0, 1.0, 1.0)}
_PREVIEW = {"diffuseColor": (0.18, 0.18, 0.18), "metallic": 0.0, "roughness": 0.5, "opacity": 1.0, "ior": 1.5,
            "emissiveColor": (0.0, 0.0, 0.0), "opacityThreshold": 0.0}
_HANDLED = {
    "standard_surface": set(_STANDARD_SURFACE) | {"normal", "specular"},
    "open_pbr_surface": set(_OPEN_PBR) | {"geometry_normal", "specular_weight"},
    "UsdPreviewSurface": set(_PREVIEW) | {"normal", "useSpecularWorkflow", "specularColor"},
}


#: The base-colour input of each supported shader: the one a ``geompropvalue`` may feed.
_COLOR_INPUTS = {"base_color", "diffuseColor"}


def _mx():
    try:
        import MaterialX  # noqa: N813
    except ImportError:  # pragma: no cover - a dependency of the package
        return None
    return MaterialX


def find_documents(stage, pxr) -> dict[str, list[tuple[str, str]]]:
    """Prim path in the stage → [(absolute .mtlx path, the document prim path it stands for)].

    Every reference to a ``.mtlx`` asset on any prim of the stage, resolved relative to the
    layer that authors it (a prim may reference several documents).
    """
    Sdf = pxr.Sdf
    out: dict[str, list[tuple[str, str]]] = {}
    for prim in stage.TraverseAll():
        for spec in prim.GetPrimStack():
            refs = spec.referenceList
            items = list(refs.explicitItems) + list(refs.prependedItems) + list(refs.appendedItems)
            for ref in items:
                if not str(ref.assetPath).lower().endswith(".mtlx"):
                    continue
                path = Sdf.ComputeAssetPathRelativeToLayer(spec.layer, ref.assetPath) if hasattr(Sdf, "ComputeAssetPathRelativeToLayer") else spec.layer.ComputeAbsolutePath(ref.assetPath)
                entry = (str(path), str(ref.primPath) if ref.primPath else "/MaterialX")
                out.setdefault(str(prim.GetPath()), [])
                if entry not in out[str(prim.GetPath())]:
                    out[str(prim.GetPath())].append(entry)
    return out


def locate(target: str, documents: dict[str, list[tuple[str, str]]]) -> tuple[tuple[str, ...], str] | None:
    """(candidate document paths, material name) for a binding target under a prim that
    references documents; the first candidate that holds the material is the one."""
    best = None
    for prim_path in documents:
        if target == prim_path or target.startswith(prim_path + "/"):
            if best is None or len(prim_path) > len(best):
                best = prim_path
    if best is None:
        return None
    names = []
    for doc, doc_prim in documents[best]:
        inner = (doc_prim.rstrip("/") + target[len(best):]).strip("/").split("/")
        # usdMtlx lays materials out at /MaterialX/Materials/<name>.
        names.append(inner[2] if len(inner) >= 3 and inner[:2] == ["MaterialX", "Materials"] else inner[-1])
    return tuple(doc for doc, _ in documents[best]), names[0]


@dataclasses.dataclass
class _Reader:
    doc: Any
    folder: Path
    key: str
    warn: Callable[[str], None]
    texture: Callable[..., Any]

    def node_of(self, inp):
        """The node an input reads (through a nodegraph output), or None for a value."""
        if inp.getNodeName():
            return inp.getConnectedNode()
        ng_name = inp.getNodeGraphString()
        if ng_name:
            ng = self.doc.getNodeGraph(ng_name)
            out = ng.getOutput(inp.getOutputString()) if ng is not None else None
            if ng is None or out is None:
                self.warn(f"material {self.key}: input {inp.getName()}: nodegraph {ng_name} output {inp.getOutputString()!r} not found; using the default")
                return None
            return out.getConnectedNode()
        return None

    def value(self, shader, name: str, default, kind: str):
        """A constant, a Texture, or ``default`` (with a warning for what cannot be read)."""
        inp = shader.getInput(name)
        if inp is None:
            return default if default is None else _as(default, kind)
        node = self.node_of(inp)
        if node is None:
            v = inp.getValue()
            if v is None:
                return default
            return _as(v, kind)
        cat = node.getCategory()
        if kind == "normal" and cat == "normalmap":
            src = node.getInput("in")
            img = self.node_of(src) if src is not None else None
            if img is None or img.getCategory() not in ("image", "tiledimage"):
                self.warn(f"material {self.key}: input {name}: normalmap without an image; ignored")
                return None
            s = node.getInputValue("scale")
            s = float(s) if isinstance(s, (int, float)) else 1.0
            # A normal map stores n·0.5 + 0.5; the x and y tilt scale with 'scale'.
            return self.image(img, name, "normal", scale=(2 * s, 2 * s, 2.0, 1.0), bias=(-s, -s, -1.0, 0.0))
        if cat in ("image", "tiledimage") and kind != "normal":
            tex = self.image(node, name, kind)
            return tex if tex is not None else (default if default is None else _as(default, kind))
        if cat == "geompropvalue" and name in _COLOR_INPUTS:
            return (1.0, 1.0, 1.0)  # the primvar reaches the meshes as Mesh.colors (see color_primvar)
        self.warn(f"material {self.key}: input {name} reads a {cat} node, which is not supported; using the default")
        return default

    def image(self, node, name: str, kind: str, scale=(1.0, 1.0, 1.0, 1.0), bias=(0.0, 0.0, 0.0, 0.0)):
        file_inp = node.getInput("file")
        if file_inp is None:
            self.warn(f"material {self.key}: input {name}: image node {node.getName()} has no file; using the default")
            return None
        rel = file_inp.getResolvedValueString()
        path = (self.folder / rel).resolve() if not os.path.isabs(rel) else Path(rel)
        if not path.is_file():
            self.warn(f"material {self.key}: input {name}: texture file {rel} not found (relative to {self.folder}); using the default")
            return None
        cs = file_inp.getActiveColorSpace() if hasattr(file_inp, "getActiveColorSpace") else ""
        cs = cs or file_inp.getColorSpace() or self.doc.getColorSpace() or ""
        tiled = node.getCategory() == "tiledimage"
        if tiled and (node.getInput("realworldimagesize") or node.getInput("realworldtilesize")):
            self.warn(f"material {self.key}: input {name}: realworldimagesize / realworldtilesize are ignored")
        return image_texture(self.texture, self.warn, self.key, name, kind, path, rel, cs,
                             node.getInputValue("uvtiling") if tiled else None,
                             node.getInputValue("uvoffset") if tiled else None, scale, bias)


def image_texture(texture: Callable[..., Any], warn: Callable[[str], None], key: str, name: str, kind: str,
                  path: Path, shown: str, color_space: str, tiling, offset,
                  scale=(1.0, 1.0, 1.0, 1.0), bias=(0.0, 0.0, 0.0, 0.0)):
    """The Texture of an ``image`` / ``tiledimage`` node (``tiling``/``offset``: its uvtiling and uvoffset, or None)."""
    from .textures import canonical_color_space

    space = canonical_color_space(color_space)
    if space is None:
        warn(f"material {key}: texture {shown}: colour space {color_space!r} is not supported "
             f"(sRGB, raw, ACEScg and their MaterialX/OCIO names are); decoded as auto")
        space = "auto"
    channels = "rgb" if kind in ("color", "normal") else "r"
    tex = texture(str(path), channels=channels, color_space=space, scale=scale, bias=bias)
    if tiling is not None or offset is not None:
        sx, sy = (float(tiling[0]), float(tiling[1])) if tiling is not None else (1.0, 1.0)
        ox, oy = (float(offset[0]), float(offset[1])) if offset is not None else (0.0, 0.0)
        if (sx, sy, ox, oy) != (1.0, 1.0, 0.0, 0.0):
            tex = dataclasses.replace(tex, st_transform=np.array([[sx, 0.0, ox], [0.0, sy, oy]]))
    return tex


def _as(v, kind: str):
    if kind == "float":
        return float(v) if isinstance(v, (int, float)) else float(np.mean([float(x) for x in v]))
    vals = [float(x) for x in v] if not isinstance(v, (int, float)) else [float(v)] * 3
    return tuple(vals[:3])


def _scaled(value, factor: float):
    """``value`` × ``factor`` for a constant colour/float or a Texture."""
    if factor == 1.0:
        return value
    if isinstance(value, tuple):
        return tuple(x * factor for x in value)
    if isinstance(value, float):
        return value * factor
    return dataclasses.replace(value, data=value.data * np.float32(factor))


def material_inputs(documents, name: str, key: str, warn: Callable[[str], None], texture: Callable[..., Any]) -> dict | None:
    """Keyword arguments of :class:`Material` for material ``name``, from the first of
    ``documents`` (paths) that holds it, or None.

    None (after a warning naming the file) when the package is missing, a file does not
    parse, no document holds the material or its surface shader is not supported.
    """
    mx = _mx()
    documents = [documents] if isinstance(documents, str) else list(documents)
    if mx is None:
        warn(f"material {key}: {documents[0]} is a MaterialX document and the 'materialx' package is not installed; using default inputs")
        return None
    material = doc = document = None
    for document in documents:
        doc = mx.createDocument()
        try:
            mx.readFromXmlFile(doc, str(document))
        except (mx.ExceptionParseError, mx.ExceptionFileMissing) as exc:
            warn(f"material {key}: {document}: not a readable MaterialX document ({type(exc).__name__}: {exc}); skipped")
            continue
        material = doc.getChild(name)
        if material is not None and material.getCategory() == "surfacematerial":
            break
        material = None
    if material is None:
        warn(f"material {key}: no surfacematerial {name!r} in {', '.join(map(str, documents))}; using default inputs")
        return None
    shaders = mx.getShaderNodes(material)
    if not shaders:
        warn(f"material {key}: surfacematerial {name} in {document} has no surface shader; using default inputs")
        return None
    shader = shaders[0]
    cat = shader.getCategory()
    if cat not in _HANDLED:
        warn(f"material {key}: {cat} (MaterialX) is not supported (standard_surface, open_pbr_surface, UsdPreviewSurface are); using default inputs")
        return None
    r = _Reader(doc, Path(document).parent, key, warn, texture)
    for inp in shader.getInputs():
        if inp.getName() not in _HANDLED[cat]:
            warn(f"material {key}: MaterialX input {cat}.{inp.getName()} is not supported; ignored")
    return surface_inputs(cat, lambda name, default, kind: r.value(shader, name, default, kind), key, warn)


def surface_inputs(cat: str, value: Callable[[str, Any, str], Any], key: str, warn: Callable[[str], None]) -> dict:
    """Keyword arguments of :class:`Material` for a ``cat`` surface shader (a key of ``_HANDLED``).

    ``value(name, default, kind)`` reads one input as a constant, a Texture or ``default``;
    it is the one thing that differs between a ``.mtlx`` document and MaterialX nodes
    encoded as UsdShade prims, so both share this mapping.
    """
    kw: dict = {}
    if cat == "standard_surface":
        d = _STANDARD_SURFACE
        base = value("base", d["base"], "float")
        color = value("base_color", d["base_color"], "color")
        coat = value("coat", d["coat"], "float")
        coat_color = value("coat_color", d["coat_color"], "color")
        if not isinstance(base, float):
            warn(f"material {key}: a textured standard_surface.base is not supported; using 1")
            base = 1.0
        if not isinstance(coat, float):
            warn(f"material {key}: a textured standard_surface.coat is not supported; using 1")
            coat = 1.0
        if coat > 0 and coat_color != (1.0, 1.0, 1.0):
            if isinstance(coat_color, tuple):
                tint = tuple(1.0 - coat + coat * c for c in coat_color)
                color = tuple(a * t for a, t in zip(color, tint)) if isinstance(color, tuple) else _tint(color, tint)
            elif isinstance(color, tuple) and color == (1.0, 1.0, 1.0) and coat == 1.0:
                color = coat_color  # a white base under a textured coat: the coat gives the colour
            else:
                warn(f"material {key}: a textured coat_color over a coloured base is not supported; the coat tint is ignored")
        kw["diffuse_color"] = _scaled(color, base)
        kw["metallic"] = value("metalness", d["metalness"], "float")
        kw["roughness"] = value("specular_roughness", d["specular_roughness"], "float")
        ior = value("specular_IOR", d["specular_IOR"], "float")
        kw["ior"] = ior if isinstance(ior, float) else 1.5
        opacity = value("opacity", d["opacity"], "float")
        kw["opacity"] = opacity
        emission = value("emission", d["emission"], "float")
        ecol = value("emission_color", d["emission_color"], "color")
        if isinstance(emission, float) and emission > 0:
            kw["emissive_color"] = _scaled(ecol, emission)
        normal = value("normal", None, "normal")
    elif cat == "open_pbr_surface":
        d = _OPEN_PBR
        weight = value("base_weight", d["base_weight"], "float")
        color = value("base_color", d["base_color"], "color")
        kw["diffuse_color"] = _scaled(color, weight if isinstance(weight, float) else 1.0)
        kw["metallic"] = value("base_metalness", d["base_metalness"], "float")
        kw["roughness"] = value("specular_roughness", d["specular_roughness"], "float")
        ior = value("specular_ior", d["specular_ior"], "float")
        kw["ior"] = ior if isinstance(ior, float) else 1.5
        kw["opacity"] = value("geometry_opacity", d["geometry_opacity"], "float")
        lum = value("emission_luminance", d["emission_luminance"], "float")
        ecol = value("emission_color", d["emission_color"], "color")
        if isinstance(lum, float) and lum > 0:
            kw["emissive_color"] = _scaled(ecol, lum)
        normal = value("geometry_normal", None, "normal")
    else:
        d = _PREVIEW
        kw["diffuse_color"] = value("diffuseColor", d["diffuseColor"], "color")
        kw["metallic"] = value("metallic", d["metallic"], "float")
        kw["roughness"] = value("roughness", d["roughness"], "float")
        kw["opacity"] = value("opacity", d["opacity"], "float")
        kw["emissive_color"] = value("emissiveColor", d["emissiveColor"], "color")
        for field, inp_name in (("ior", "ior"), ("opacity_threshold", "opacityThreshold")):
            v = value(inp_name, d[inp_name], "float")
            kw[field] = v if isinstance(v, float) else d[inp_name]
        normal = value("normal", None, "normal")
    if normal is not None and not isinstance(normal, tuple):
        kw["normal"] = normal
    return {k: v for k, v in kw.items() if v is not None}


def color_primvar(documents, name: str) -> tuple[str, tuple[float, float, float]] | None:
    """(primvar name, default rgb) when material ``name``'s base colour is a ``geompropvalue``, else None.

    The node's ``geomprop`` names the primvar (USD's usdMtlx reads it so); its ``default``
    (0 when unauthored, as the node definition says) stands in where a gprim lacks it.
    Errors are left to :func:`material_inputs`, which warns about them.
    """
    mx = _mx()
    if mx is None:
        return None
    for document in [documents] if isinstance(documents, str) else list(documents):
        doc = mx.createDocument()
        try:
            mx.readFromXmlFile(doc, str(document))
        except (mx.ExceptionParseError, mx.ExceptionFileMissing):
            continue
        material = doc.getChild(name)
        if material is None or material.getCategory() != "surfacematerial":
            continue
        shaders = mx.getShaderNodes(material)
        if not shaders:
            return None
        r = _Reader(doc, Path(document).parent, name, lambda _msg: None, lambda *a, **k: None)
        for inp_name in _COLOR_INPUTS:
            inp = shaders[0].getInput(inp_name)
            node = r.node_of(inp) if inp is not None else None
            if node is not None and node.getCategory() == "geompropvalue":
                prop = node.getInputValue("geomprop")
                default = node.getInputValue("default")
                rgb = _as(default, "color") if default is not None else (0.0, 0.0, 0.0)
                return (str(prop) if prop else "", tuple(float(x) for x in rgb))
        return None
    return None


def _tint(tex, tint):
    t = np.asarray(tint, dtype=np.float32)[: tex.data.shape[2]]
    return dataclasses.replace(tex, data=tex.data * t)
