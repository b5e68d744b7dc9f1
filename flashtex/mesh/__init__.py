"""Triangle meshes: the type, reading files, normals, welding, parts, UV unwrapping, surface samples.

* :mod:`~flashtex.mesh.triangle_mesh`: :class:`~flashtex.mesh.triangle_mesh.Mesh` and ``MeshError``.
* :mod:`~flashtex.mesh.header`: face counts read from file headers, before loading.
* :mod:`~flashtex.mesh.load`: ``load_mesh`` (GLB, glTF, OBJ, PLY, STL) into normalised space.
* :mod:`~flashtex.mesh.glb`: the GLB container read and written (the one place that knows it).
* :mod:`~flashtex.mesh.gltf_plain`: any glTF 2.0 (Draco, meshopt, quantized, strips, fans,
  instancing) checked and rewritten as a plain GLB; one reason per malformed file. It reads
  through :mod:`~flashtex.mesh.gltf_doc` (the JSON, with errors naming the JSON path),
  :mod:`~flashtex.mesh.gltf_buffers` (buffers, views, accessors), :mod:`~flashtex.mesh.gltf_nodes`
  (the node tree, instancing), :mod:`~flashtex.mesh.gltf_materials` (images, materials) and
  :mod:`~flashtex.mesh.gltf_uv` (the UV set a material reads, its texture transform).
* :mod:`~flashtex.mesh.asset_zip`: an asset zip checked and unpacked into one folder, its mesh found.
* :mod:`~flashtex.mesh.polygons`, :mod:`~flashtex.mesh.obj_polygons`, :mod:`~flashtex.mesh.ply`:
  OBJ and PLY polygons ear-clipped as the file means them (bridge polygons with holes too).
* :mod:`~flashtex.mesh.normalize`, :mod:`~flashtex.mesh.normals`, :mod:`~flashtex.mesh.weld`,
  :mod:`~flashtex.mesh.tangents`: what a loaded mesh is made of.
* :mod:`~flashtex.mesh.unwrap`: xatlas in a child process.
* :mod:`~flashtex.mesh.parts`: the pieces of a mesh that share no surface.
* :mod:`~flashtex.mesh.surface_points`: uniform random points on the surface.
* :mod:`~flashtex.mesh.vase`: the bundled sample mesh, built by code.

Imports :mod:`flashtex.core` only.
"""
