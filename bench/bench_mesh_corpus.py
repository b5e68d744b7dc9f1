"""Real-world mesh files against Blender's importers: the corpus through a real server, then Blender.

    .venv/bin/python bench/bench_mesh_corpus.py [--samples 4000] [--work DIR]

1. ``tests/mesh_corpus.py`` writes the corpus (Draco, meshopt, quantized, strips, fans, concave
   OBJ/PLY polygons and faces with holes, mirrored and instanced nodes, 32-bit indices, two UV
   sets, a base colour on TEXCOORD_1, a texture transform, an asset zip, broken files).
2. A fresh ComfyUI server takes each file as an artist gives it: uploaded to ``input/3d`` (a zip
   through ``/flashtex/upload_zip``), LoadMesh -> ProceduralTexture -> BakeUV (512) -> ExportGLB.
   Broken files must fail in LoadMesh. Textured files also go LoadMesh -> MeshMaterial ->
   ExportGLB.
3. Blender (``.venv-blender``, ``scripts/setup_blender.sh``) imports the source and the export
   (``bench/blender_geometry.py``): surface area of each and the mean distance between them. For a
   zip, the source is the mesh the server unpacked.
4. For the textured files, Blender draws the base colour of the source and of MeshMaterial's
   export (``bench/blender_colour.py``, Cycles, three views); a control row draws the
   texture-transform file with its transform removed, what a reader that ignores it shows.
5. The Khronos validator checks every export.

Prints the pass table (markdown) and writes ``corpus.json`` to the work folder. The seven files
``bench/blender_write_corpus.py`` has Blender's exporters write join the table (the seventh,
``blender_uv.glb``, reads its texture through a second UV map and a texture transform). A row passes
when the export's area is within 0.5 % of Blender's import of the source (of the file's true
area where Blender cannot import it), the mean surface distance is at most 0.1 % of the
bounding-box diagonal, and the GLB has no validator error.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests")]

from comfy_server import ComfyServer  # noqa: E402
from gltf_check import validate  # noqa: E402
from graphs import export_glb, load_mesh, node  # noqa: E402
from graphs import mesh_to_glb as graph  # noqa: E402
from mesh_corpus import CORPUS, CorpusFile, Gltf  # noqa: E402

from flashtex.mesh.glb import split_glb  # noqa: E402

BLENDER_PYTHON = REPO / ".venv-blender" / "bin" / "python"


BLENDER_FILES = (
    "blender.glb",
    "blender_draco.glb",
    "blender_separate.gltf",
    "blender.obj",
    "blender.ply",
    "blender.stl",
    "blender_uv.glb",
)


def material_graph(mesh_file: str, prefix: str) -> dict:
    """LoadMesh -> MeshMaterial -> ExportGLB: the file's own textures re-exported."""
    return {
        "1": load_mesh(mesh_file),
        "2": node("FlashTexMeshMaterial", mesh=["1", 0], max_resolution=256),
        "3": export_glb(["2", 0], prefix),
    }


def through_server(
    work: Path, names: list[str], textured: list[str]
) -> tuple[dict[str, Path], dict[str, str], dict[str, Path], dict[str, Path]]:
    """Every file of ``work/src`` uploaded; the exports of ``names`` that LoadMesh took, its
    messages for those it refused, MeshMaterial's exports of ``textured``, and the file each
    upload is on the server (a zip's mesh where it was unpacked)."""
    server = ComfyServer(work / "comfy")
    server.start()
    exports, errors, materials, on_server = {}, {}, {}, {}
    try:
        for path in sorted((work / "src").iterdir()):
            if path.is_file():
                on_server[path.name] = server.upload_mesh(path)
        for name in names:
            result = server.run(graph(on_server[name], f"corpus/{name.replace('.', '_')}"))
            if result.ok:
                exports[name] = server.saved_glb(result, "4")
            else:
                errors[name] = (result.error or {}).get("exception_message", result.error_text())
        for name in textured:
            result = server.run(material_graph(on_server[name], f"corpus/material_{name.replace('.', '_')}"))
            if result.ok:
                materials[name] = server.saved_glb(result, "3")
            else:
                errors[f"{name} (MeshMaterial)"] = result.error_text()
    finally:
        server.stop()
    return exports, errors, materials, {k: server.input_dir / v for k, v in on_server.items()}


def blender_compare(
    work: Path, exports: dict[str, Path], samples: int, sources: dict[str, Path]
) -> dict[str, dict]:
    job = work / "blender_job.json"
    pairs = [[str(sources[name]), str(path)] for name, path in exports.items()]
    job.write_text(json.dumps({"pairs": pairs, "samples": samples}))
    subprocess.run([str(BLENDER_PYTHON), str(REPO / "bench" / "blender_geometry.py"), str(job)], check=True)
    return dict(zip(exports, json.loads(job.with_suffix(".out.json").read_text()), strict=True))


def without_transform(source: Path, dest: Path) -> Path:
    """The GLB ``source`` with its materials' KHR_texture_transform removed (the control row)."""
    text, binary = split_glb(source.read_bytes(), source.name)
    doc = json.loads(text)
    for material in doc.get("materials", []):
        material.get("pbrMetallicRoughness", {}).get("baseColorTexture", {}).pop("extensions", None)
    g = Gltf()
    g.doc, g.blob = doc, bytearray(binary or b"")
    return g.glb(dest)


def colour_compare(work: Path, materials: dict[str, Path]) -> dict[str, dict]:
    """Blender's base colour of each textured source against MeshMaterial's export of it, and a
    control: the transform file without its transform against the same export."""
    pairs = {name: [str(work / "src" / name), str(path)] for name, path in materials.items()}
    if "texture_transform.glb" in materials:
        control = without_transform(work / "src" / "texture_transform.glb", work / "control_no_transform.glb")
        pairs["control: texture_transform.glb read without its transform"] = [
            str(control),
            str(materials["texture_transform.glb"]),
        ]
    job = work / "blender_colour_job.json"
    job.write_text(json.dumps({"pairs": list(pairs.values())}))
    script = REPO / "bench" / "blender_colour.py"
    subprocess.run([str(BLENDER_PYTHON), str(script), str(job)], check=True, capture_output=True)
    rows = json.loads(job.with_suffix(".out.json").read_text())
    return dict(zip(pairs, rows, strict=True))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=4000)
    parser.add_argument("--work", type=Path, default=None)
    args = parser.parse_args()
    if not BLENDER_PYTHON.exists():
        raise SystemExit("no Blender: run `bash scripts/setup_blender.sh` first (bpy in .venv-blender)")
    work = args.work or Path(tempfile.mkdtemp(prefix="flashtex-corpus-"))
    (work / "src").mkdir(parents=True)
    present = [c for c in CORPUS if c.needs is None or importlib.util.find_spec(c.needs)]
    for entry in present:
        entry.write(work / "src")
    script = REPO / "bench" / "blender_write_corpus.py"
    subprocess.run([str(BLENDER_PYTHON), str(script), str(work / "src")], check=True, capture_output=True)
    textured = [c.name for c in present if c.colour is not None] + ["blender_uv.glb"]
    exports, errors, materials, sources = through_server(
        work, [c.name for c in present] + list(BLENDER_FILES), textured
    )
    blender = blender_compare(work, exports, args.samples, sources)
    colours = colour_compare(work, materials)
    reports = dict(zip(exports, validate(*exports.values()), strict=True)) if exports else {}
    expected = {c.name: c for c in CORPUS}
    expected.update({name: CorpusFile(name, lambda d: d, area=float("nan")) for name in BLENDER_FILES})
    rows = []
    print(
        "| file | outcome | export area / reference | reference | mean distance (% diag) | Khronos | pass |"
    )
    print("|---|---|---|---|---|---|---|")
    for entry in expected.values():
        if entry.name not in exports and entry.name not in errors:
            print(f"| {entry.name} | skipped: needs {entry.needs} | | | | | |")
            continue
        if entry.name in errors:
            ok = entry.error is not None and entry.name in errors[entry.name]
            ok = ok and re.search(entry.error, errors[entry.name]) is not None
            message = errors[entry.name].replace("|", "/").strip()
            rows.append({"file": entry.name, "refused": message, "pass": ok})
            print(f"| {entry.name} | refused: {message} | | | | | {'yes' if ok else 'NO'} |")
            continue
        b = blender[entry.name]
        if "source_area" in b:
            reference, what = b["source_area"], "Blender's import"
        else:
            reference, what = entry.area, f"true area (Blender: {b.get('source_error', '?')})"
        ratio = b["export_area"] / reference if reference else float("nan")
        distance = b.get("mean_distance")
        errors_k = reports[entry.name]["numErrors"]
        ok = entry.error is None and abs(ratio - 1) <= 0.005 and errors_k == 0
        ok = ok and (distance is None or distance <= 0.001)
        rows.append(
            {
                "file": entry.name,
                "ratio": ratio,
                "reference": what,
                "distance": distance,
                "khronos": errors_k,
                "pass": ok,
            }
        )
        dist = "n/a" if distance is None else f"{100 * distance:.4f}"
        verdict = "yes" if ok else "NO"
        print(f"| {entry.name} | exported | {ratio:.5f} | {what} | {dist} | {errors_k} | {verdict} |")
    print("\n| textured file (MeshMaterial's export) | base colour difference (Blender, Cycles) | pass |")
    print("|---|---|---|")
    for name, c in colours.items():
        control = name.startswith("control:")
        ok = "colour_difference" in c and (
            c["colour_difference"] > 0.1 if control else c["colour_difference"] < 0.01
        )
        rows.append({"file": name, "colour_difference": c.get("colour_difference"), "pass": ok})
        shown = f"{c['colour_difference']:.4f}" if "colour_difference" in c else c.get("error", "?")
        print(f"| {name} | {shown} | {'yes' if ok else 'NO'} |")
    (work / "corpus.json").write_text(
        json.dumps({"rows": rows, "blender": blender, "colours": colours}, indent=1)
    )
    print(f"\n{sum(r['pass'] for r in rows)} of {len(rows)} pass; details in {work / 'corpus.json'}")


if __name__ == "__main__":
    main()
