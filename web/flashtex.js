// FlashTex's frontend extension: upload buttons on LoadMesh (meshes and their sidecar files),
// EnvironmentLight (.hdr / .exr) and LoadReferenceViews (a sheet of views, a camera rig), and a
// mesh file dropped on the canvas becomes a LoadMesh node.
// Plain JavaScript, nothing to build. Files go through ComfyUI's own POST /upload/image into
// input/3d/ (the server refuses paths that leave the folder); an asset .zip goes to the pack's
// POST /flashtex/upload_zip, which checks it and unpacks it into one folder there; LoadMesh checks
// size and face limits when it runs.
import { app } from "../../scripts/app.js";
import { api } from "../../scripts/api.js";

const MESH = [".glb", ".gltf", ".obj", ".ply", ".stl"];
// What a .gltf or .obj may refer to by name: uploaded beside it, under the same names.
const SIDECARS = [".bin", ".mtl", ".png", ".jpg", ".jpeg", ".webp", ".ktx2"];
// A download as artists get it: the mesh and its sidecars in one zip.
const ZIP = [".zip"];
const HDR = [".hdr", ".exr"];
const IMAGES = [".png", ".jpg", ".jpeg", ".webp"];
const RIGS = [".json", ".glb", ".gltf"];
const SUBFOLDER = "3d";

// Per node type, one button per file widget.
const UPLOADERS = {
  FlashTexLoadMesh: [
    { widget: "mesh_file", label: "upload mesh", accept: [...MESH, ...SIDECARS, ...ZIP], main: [...MESH, ...ZIP] },
  ],
  FlashTexEnvironmentLight: [{ widget: "environment", label: "upload environment", accept: HDR, main: HDR }],
  FlashTexLoadReferenceViews: [
    { widget: "sheet", label: "upload sheet", accept: IMAGES, main: IMAGES },
    { widget: "rig", label: "upload rig", accept: [...RIGS, ".bin"], main: RIGS },
  ],
};

const ext = (name) => name.slice(name.lastIndexOf(".")).toLowerCase();

async function uploadFile(file, overwrite) {
  const body = new FormData();
  body.append("image", file);
  body.append("subfolder", SUBFOLDER);
  body.append("type", "input");
  body.append("overwrite", overwrite ? "true" : "false");
  const response = await api.fetchApi("/upload/image", { method: "POST", body });
  if (response.status !== 200) {
    throw new Error(`${file.name}: the server refused the upload (${response.status} ${response.statusText})`);
  }
  const data = await response.json();
  return data.subfolder ? `${data.subfolder}/${data.name}` : data.name;
}

// An asset zip: unpacked on the server, the name of the mesh inside it back.
async function uploadZip(file) {
  const body = new FormData();
  body.append("file", file);
  const response = await api.fetchApi("/flashtex/upload_zip", { method: "POST", body });
  const data = await response.json().catch(() => ({}));
  if (response.status !== 200) {
    throw new Error(data.error || `${file.name}: the server refused the zip (${response.status})`);
  }
  return data.name;
}

// The server's current list for the combo (it lists input/ when asked), so a new file shows up.
async function refreshOptions(node, widgetName) {
  const response = await api.fetchApi(`/object_info/${encodeURIComponent(node.type)}`);
  const info = (await response.json())[node.type];
  const spec = info.input.required[widgetName] || info.input.optional[widgetName];
  const options = Array.isArray(spec[0]) ? spec[0] : spec[1].options;
  const widget = node.widgets.find((w) => w.name === widgetName);
  widget.options.values = options;
  return widget;
}

// Upload ``files`` for ``node`` and select the first main file (a mesh, an environment, a sheet
// or a rig) in the widget of the node's ``which``-th uploader.
async function uploadTo(node, files, which = 0) {
  const cfg = UPLOADERS[node.comfyClass || node.type][which];
  const accepted = files.filter((f) => cfg.accept.includes(ext(f.name)));
  const main = accepted.filter((f) => cfg.main.includes(ext(f.name)));
  if (!main.length) {
    throw new Error(`none of ${files.map((f) => f.name).join(", ")} is a ${cfg.main.join(" / ")} file`);
  }
  // A set (a .gltf and its .bin, an .obj and its .mtl) keeps its names: they refer to each other.
  const overwrite = accepted.length > 1;
  let selected = null;
  for (const file of accepted) {
    const name = ZIP.includes(ext(file.name)) ? await uploadZip(file) : await uploadFile(file, overwrite);
    if (selected === null && cfg.main.includes(ext(file.name))) selected = name;
  }
  const widget = await refreshOptions(node, cfg.widget);
  widget.value = selected;
  widget.callback?.(selected);
  node.setDirtyCanvas?.(true, true);
  return selected;
}

function report(error) {
  const text = `FlashTex upload: ${error.message || error}`;
  console.warn(text);
  app.extensionManager?.toast?.add({ severity: "error", summary: "FlashTex", detail: text, life: 8000 });
}

function pickFiles(accept) {
  return new Promise((resolve) => {
    const input = document.createElement("input");
    input.type = "file";
    input.multiple = true;
    input.accept = accept.join(",");
    input.style.display = "none";
    input.onchange = () => {
      resolve(Array.from(input.files));
      input.remove();
    };
    document.body.appendChild(input);
    input.click();
  });
}

app.registerExtension({
  name: "FlashTex.Upload",
  nodeCreated(node) {
    (UPLOADERS[node.comfyClass || node.type] || []).forEach((cfg, which) => {
      if (node.widgets?.some((w) => w.name === cfg.label)) return;
      const pick = async () => {
        const files = await pickFiles(cfg.accept);
        if (files.length) await uploadTo(node, files, which).catch(report);
      };
      // Not a value: neither saved in widgets_values nor sent to the server.
      const button = node.addWidget("button", cfg.label, null, pick, { serialize: false });
      button.serialize = false;
    });
  },
  async setup() {
    // A mesh dropped on the canvas: a LoadMesh node holding it, where it was dropped. Other
    // files go on to ComfyUI's own handler (images, workflows).
    const canvas = app.canvasEl || document.getElementById("graph-canvas");
    if (!canvas) return;
    canvas.addEventListener(
      "drop",
      async (event) => {
        const files = Array.from(event.dataTransfer?.files || []);
        if (!files.some((f) => [...MESH, ...ZIP].includes(ext(f.name)))) return;
        event.preventDefault();
        event.stopImmediatePropagation();
        const node = window.LiteGraph.createNode("FlashTexLoadMesh");
        const [x, y] = app.canvas.convertEventToCanvasOffset(event);
        node.pos = [x, y];
        app.graph.add(node);
        await uploadTo(node, files).catch(report);
      },
      true,
    );
  },
});

// For tests and other extensions: the same path the button takes, without the file picker.
window.flashtexUpload = uploadTo;
