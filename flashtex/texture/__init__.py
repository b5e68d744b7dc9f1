"""Texture fields and what becomes of them: the hash grid, test patterns, the UV bake, the GLB.

* :mod:`~flashtex.texture.field`: the protocol, ``field(points) -> material maps``.
* :mod:`~flashtex.texture.hashgrid`: FlashTex's hash grid + MLP.
* :mod:`~flashtex.texture.procedural`: analytic fields with known values.
* :mod:`~flashtex.texture.uv_raster`, :mod:`~flashtex.texture.bake`: texels to surface points to maps.
* :mod:`~flashtex.texture.gltf`: the glTF 2.0 metallic-roughness GLB writer.

Imports :mod:`flashtex.core` and :mod:`flashtex.mesh`.
"""
