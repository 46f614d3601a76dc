"""The GL passes of :class:`rtcompare.gl.renderer.Renderer`, one module per pass.

Each module is named after its pass and shader (``shaders/<pass>.glsl``) and says
in its docstring which frame targets it reads and writes. A pass function takes
the :class:`~rtcompare.gl.renderer.Renderer` (which owns the context, the uploaded
scene, the frame targets and the program cache) as its first argument; the
renderer's ``_render`` calls them in order, each inside its timer query:

1. :mod:`.gbuffer` (``gbuffer``)
2. :mod:`.shadow_maps` (``shadow_maps``), or for ray-traced shadows :mod:`.raytrace`
   (the hierarchy, built and uploaded once per Renderer, under ``shadow_maps``)
3. :mod:`.lighting` (``lighting``, ``shadow_denoise``)
4. :mod:`.ao` (``back_depth``, ``ssao``, ``ao_blur``)
5. :mod:`.composite` (``composite``)
6. :mod:`.readback` (``readback``, CPU)
"""
