"""Images of a mesh: cameras, visibility, shading, shadows, condition images, previews.

* :mod:`~flashtex.render.cameras`: look-at pinhole cameras and FlashTex's canonical views.
* :mod:`~flashtex.render.raster` (API) over :mod:`~flashtex.render.raster_torch`,
  :mod:`~flashtex.render.raster_embree` and :mod:`~flashtex.render.raster_nvdiffrast`; they fill a
  :mod:`~flashtex.render.visibility`.
* :mod:`~flashtex.render.gbuffer`: the surface a camera sees, and materials shaded on it.
* :mod:`~flashtex.render.shading`: glTF's BRDF under the split sum; its Monte Carlo ground truth is
  :mod:`~flashtex.render.shading_reference`.
* :mod:`~flashtex.render.occlusion`: the sky each surface point sees (shadows).
* :mod:`~flashtex.render.condition`: LightControlNet's conditioning images, depth and normals.
* :mod:`~flashtex.render.sheet`: a 2x2 sheet cut into views and put back.
* :mod:`~flashtex.render.rig`: cameras as glTF cameras and cameras.json, in the mesh file's frame.
* :mod:`~flashtex.render.reference_sheet`: a sheet of your own views, its masks and cameras.
* :mod:`~flashtex.render.view_kit`: the files to make views elsewhere (rig, conditions, template).
* :mod:`~flashtex.render.turntable`: relight and orbit previews.

Imports :mod:`flashtex.core`, :mod:`flashtex.mesh`, :mod:`flashtex.light` and :mod:`flashtex.texture`.
"""
