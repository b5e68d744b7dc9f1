"""Environment light: the lat-long map, GGX, the prefiltered split-sum light, built-in maps.

* :mod:`~flashtex.light.latlong`: directions <-> texels in Blender's and three.js's layout.
* :mod:`~flashtex.light.ggx`: GGX D, G, F, their sampling and the split-sum FG table.
* :mod:`~flashtex.light.prefiltered`: :class:`~flashtex.light.prefiltered.EnvironmentLight`.
* :mod:`~flashtex.light.builtin`: the built-in studio and outdoor maps; HDR/EXR files.

Imports :mod:`flashtex.core` only.
"""
