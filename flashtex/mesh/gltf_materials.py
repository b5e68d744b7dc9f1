"""A glTF file's images and materials, carried into the plain GLB: images embedded, each material
reduced to the core metallic-roughness fields the pack reads."""

from __future__ import annotations

import os
from typing import Any

from .glb import GlbBuilder
from .gltf_buffers import Views, data_uri, inside
from .gltf_doc import GltfDoc, is_int, is_number, is_numbers
from .gltf_uv import material_source, slot_fits


def embed_images(doc: GltfDoc, views: Views, folder: str, out: GlbBuilder) -> list[int | None]:
    """The output bufferView of each image, None for one that cannot be read (left untextured)."""
    found: list[int | None] = []
    for i, image in enumerate(doc.items("images")):
        path = f"images[{i}]"
        data = None
        if "bufferView" in image:
            data = views[doc.index(image, "bufferView", "bufferViews", path)]
        elif isinstance(uri := image.get("uri"), str):
            data = data_uri(uri)
            if data is None and (file := inside(folder, uri)) is not None and os.path.isfile(file):
                with open(file, "rb") as f:
                    data = f.read()
        found.append(None if data is None else out.view(data))
    return found


def carry_materials(doc: GltfDoc, gltf: dict, images: list[int | None]) -> None:
    """Copy materials, textures and samplers, keeping only well-typed core fields.

    A material is not geometry: a field of the wrong type, or a texture whose image cannot be
    read, is dropped rather than refusing the mesh.
    """
    samplers = [
        {k: v for k, v in sampler.items() if k in ("magFilter", "minFilter", "wrapS", "wrapT") and is_int(v)}
        for sampler in doc.items("samplers")
    ]
    new_image = {i: k for k, i in enumerate(i for i, v in enumerate(images) if v is not None)}
    remap, kept = {}, []
    for t, texture in enumerate(doc.items("textures")):
        source = texture.get("source")
        if not (is_int(source) and source in new_image):
            continue
        remap[t] = len(kept)
        entry = {"source": new_image[source]}
        if is_int(texture.get("sampler")) and 0 <= texture["sampler"] < len(samplers):
            entry["sampler"] = texture["sampler"]
        kept.append(entry)
    gltf["materials"] = [_material(m, remap) for m in doc.items("materials")]
    gltf["textures"], gltf["samplers"] = kept, samplers
    gltf["images"] = [
        {"bufferView": v, "mimeType": _mime(doc.items("images")[i])}
        for i, v in enumerate(images)
        if v is not None
    ]
    for key in ("materials", "textures", "samplers", "images"):
        if not gltf[key]:
            del gltf[key]


def _material(material: dict, textures: dict[int, int]) -> dict:
    """A material's core fields that have the right types; texture slots re-indexed.

    Slots read ``TEXCOORD_0`` as written (:mod:`flashtex.mesh.gltf_uv`: the UV set the material
    keeps, its transform applied); a slot reading other UVs than that is dropped.
    """
    source = material_source(material)

    def slot(info: Any, extra: tuple[str, ...] = ()) -> dict | None:
        if not isinstance(info, dict) or not is_int(info.get("index")) or info["index"] not in textures:
            return None
        if not slot_fits(info, source):
            return None
        return {"index": textures[info["index"]], **{k: info[k] for k in extra if is_number(info.get(k))}}

    out: dict[str, Any] = {}
    if isinstance(material.get("name"), str):
        out["name"] = material["name"]
    pbr = material.get("pbrMetallicRoughness")
    if isinstance(pbr, dict):
        plain: dict[str, Any] = {}
        if is_numbers(pbr.get("baseColorFactor"), 4):
            plain["baseColorFactor"] = pbr["baseColorFactor"]
        for key in ("metallicFactor", "roughnessFactor"):
            if is_number(pbr.get(key)):
                plain[key] = pbr[key]
        for key in ("baseColorTexture", "metallicRoughnessTexture"):
            if (info := slot(pbr.get(key))) is not None:
                plain[key] = info
        out["pbrMetallicRoughness"] = plain
    for key, extra in (
        ("normalTexture", ("scale",)),
        ("occlusionTexture", ("strength",)),
        ("emissiveTexture", ()),
    ):
        if (info := slot(material.get(key), extra)) is not None:
            out[key] = info
    if is_numbers(material.get("emissiveFactor"), 3):
        out["emissiveFactor"] = material["emissiveFactor"]
    if material.get("alphaMode") in ("OPAQUE", "MASK", "BLEND"):
        out["alphaMode"] = material["alphaMode"]
    if is_number(material.get("alphaCutoff")):
        out["alphaCutoff"] = material["alphaCutoff"]
    if isinstance(material.get("doubleSided"), bool):
        out["doubleSided"] = material["doubleSided"]
    return out


def _mime(image: dict) -> str:
    if isinstance(image.get("mimeType"), str):
        return image["mimeType"]
    uri = str(image.get("uri", "")).lower()
    if uri.startswith("data:"):
        return uri[5:].split(";", 1)[0].split(",", 1)[0] or "image/png"
    return "image/jpeg" if uri.endswith((".jpg", ".jpeg")) else "image/png"
