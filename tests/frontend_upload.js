#!/usr/bin/env node
// An artist's first run in the real ComfyUI frontend, in headless Chromium: open a shipped
// workflow, click LoadMesh's "upload mesh" button and pick a file in the file chooser, queue the
// graph, and screenshot Preview3D's viewer before and after. Driven by tests/test_frontend.py;
// prints one JSON object on stdout (the screenshots go to --out).
//
//   node tests/frontend_upload.js --url URL --workflow FILE.json --mesh FILE --out DIR [--set JSON]
//        [--drop NAME] [--upload-only] [--expect SUFFIX] [--timeout SECONDS (600)]
//
// --expect: the end of the widget's value once uploaded (default: the file's name; an asset
// zip selects the mesh inside it).
// --drop NAME: also drop the mesh on the canvas as a file called NAME (a LoadMesh node is made).
// --set: {"NodeType": {"widget": value}} applied after loading (smaller sizes for 2 CPU cores).
'use strict';

const fs = require('fs');
const os = require('os');
const path = require('path');
const lib = require('./frontend_check.js');

function parseArgs(argv) {
  const args = { url: null, workflow: null, mesh: null, out: null, set: {}, timeoutS: 600 };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    if (a === '--url') args.url = argv[++i];
    else if (a === '--workflow') args.workflow = argv[++i];
    else if (a === '--mesh') args.mesh = argv[++i];
    else if (a === '--out') args.out = argv[++i];
    else if (a === '--set') args.set = JSON.parse(argv[++i]);
    else if (a === '--upload-only') args.uploadOnly = true;
    else if (a === '--drop') args.drop = argv[++i];
    else if (a === '--expect') args.expect = argv[++i];
    else if (a === '--timeout') args.timeoutS = Number(argv[++i]);
  }
  return args;
}

// Put a node at the top-left of the canvas at zoom 1, so its widgets are drawn where computed.
async function focusNode(page, type) {
  return page.evaluate((t) => {
    const app = window.app;
    const node = app.graph.nodes.find((n) => n.type === t);
    app.canvas.ds.scale = 1;
    app.canvas.ds.offset = [-node.pos[0] + 300, -node.pos[1] + 250];
    app.canvas.setDirty(true, true);
    return node.id;
  }, type);
}

// Page coordinates of a widget's middle (a button's) on the focused node.
async function widgetPoint(page, type, widgetName) {
  return page.evaluate(
    ([t, name]) => {
      const app = window.app;
      const node = app.graph.nodes.find((n) => n.type === t);
      const w = node.widgets.find((x) => x.name === name);
      const rect = app.canvas.canvas.getBoundingClientRect();
      const [x, y] = app.canvas.ds.convertOffsetToCanvas([node.pos[0] + node.size[0] / 2, node.pos[1] + w.last_y + 10]);
      return { x: rect.left + x, y: rect.top + y };
    },
    [type, widgetName]
  );
}

// The page rectangle of Preview3D's viewer: the node below its widgets, after putting it in view.
async function viewerBox(page) {
  await focusNode(page, 'Preview3D');
  await page.waitForTimeout(1500);
  return page.evaluate(() => {
    const app = window.app;
    const node = app.graph.nodes.find((n) => n.type === 'Preview3D');
    const rect = app.canvas.canvas.getBoundingClientRect();
    const [x0, y0] = app.canvas.ds.convertOffsetToCanvas([node.pos[0] + 10, node.pos[1] + 110]);
    const [x1, y1] = app.canvas.ds.convertOffsetToCanvas([node.pos[0] + node.size[0] - 10, node.pos[1] + node.size[1] - 10]);
    return { x: rect.left + x0, y: rect.top + y0, width: x1 - x0, height: y1 - y0 };
  });
}

// The server's history as JSON; a hostile earlier prompt may have left NaN in it (Python's
// json writes it), which only the ids and statuses read here need not survive.
async function history(url) {
  const text = await (await fetch(new URL('/api/history?max_items=64', url))).text();
  return JSON.parse(text.replace(/\b(-?Infinity|NaN)\b/g, 'null'));
}

async function waitForIdle(url, after, timeoutMs) {
  const deadline = Date.now() + timeoutMs;
  while (Date.now() < deadline) {
    const q = await (await fetch(new URL('/api/queue', url))).json();
    const h = await history(url);
    const done = Object.entries(h).filter(([id]) => !after.has(id));
    if (!q.queue_running.length && !q.queue_pending.length && done.length) return done[0];
    await new Promise((r) => setTimeout(r, 1000));
  }
  return null;
}

async function main() {
  const args = parseArgs(process.argv.slice(2));
  fs.mkdirSync(args.out, { recursive: true });
  const result = { steps: [] };
  const userDir = fs.mkdtempSync(path.join(os.tmpdir(), 'flashtex-chromium-'));
  const context = await lib.launch(userDir);
  const origin = new URL(args.url).origin;
  await context.route('**/*', (route) => {
    const u = route.request().url();
    const local = u.startsWith(origin) || u.startsWith('data:') || u.startsWith('blob:');
    return local ? route.continue() : route.abort('blockedbyclient');
  });
  try {
    const page = context.pages()[0] || (await context.newPage());
    const pageErrors = [];
    page.on('pageerror', (e) => pageErrors.push(String(e)));
    page.on('console', (m) => {
      if (m.text().startsWith('FlashTex')) pageErrors.push(m.text());
      if (process.env.FLASHTEX_DEBUG) process.stderr.write('console: ' + m.text().slice(0, 200) + '\n');
    });
    await page.goto(args.url, { waitUntil: 'load', timeout: 30000 });
    await page.waitForFunction(() => window.app && window.app.graph && window.LiteGraph, null, { timeout: 30000 });
    await page.waitForTimeout(3000);
    await lib.closeDialogs(page);
    const graph = JSON.parse(fs.readFileSync(args.workflow, 'utf8'));
    await page.evaluate(async (g) => window.app.loadGraphData(g, true, true, 'first run'), graph);
    await page.waitForTimeout(1000);
    await lib.closeDialogs(page);
    await page.evaluate((set) => {
      for (const node of window.app.graph.nodes) {
        for (const [name, value] of Object.entries(set[node.type] || {})) {
          const w = (node.widgets || []).find((x) => x.name === name);
          if (w) w.value = value;
        }
      }
    }, args.set);
    result.steps.push('loaded');

    // The upload, as the artist does it: a click on the button, a file in the chooser.
    await focusNode(page, 'FlashTexLoadMesh');
    await page.waitForTimeout(500);
    const at = await widgetPoint(page, 'FlashTexLoadMesh', 'upload mesh');
    result.click_at = at;
    process.stderr.write(JSON.stringify(at) + '\n');
    await page.screenshot({ path: path.join(args.out, 'before_upload.png') });
    await page.mouse.move(at.x, at.y);
    await page.waitForTimeout(300);
    const [chooser] = await Promise.all([
      page.waitForEvent('filechooser', { timeout: 15000 }),
      page.mouse.click(at.x, at.y, { delay: 80 })
    ]);
    result.chooser_accepts = await chooser.element().getAttribute('accept');
    await chooser.setFiles(args.mesh);
    const want = args.expect || path.basename(args.mesh);
    await page.waitForFunction(
      (name) => {
        const node = window.app.graph.nodes.find((n) => n.type === 'FlashTexLoadMesh');
        return String(node.widgets.find((w) => w.name === 'mesh_file').value).endsWith(name);
      },
      want,
      { timeout: 20000 }
    );
    result.widget_value = await page.evaluate(() => {
      const node = window.app.graph.nodes.find((n) => n.type === 'FlashTexLoadMesh');
      return node.widgets.find((w) => w.name === 'mesh_file').value;
    });
    await page.screenshot({ path: path.join(args.out, 'after_upload.png') });
    result.steps.push('uploaded');

    // A mesh dropped on the canvas becomes a LoadMesh node holding it.
    if (args.drop) {
      const bytes = Array.from(fs.readFileSync(args.mesh));
      result.dropped = await page.evaluate(async ([data, name]) => {
        const app = window.app;
        const count = () => app.graph.nodes.filter((n) => n.type === 'FlashTexLoadMesh').length;
        const before = count();
        const file = new File([new Uint8Array(data)], name, { type: 'model/gltf-binary' });
        const transfer = new DataTransfer();
        transfer.items.add(file);
        const canvas = app.canvas.canvas;
        const r = canvas.getBoundingClientRect();
        const at = { clientX: r.left + 700, clientY: r.top + 600, bubbles: true, cancelable: true, dataTransfer: transfer };
        canvas.dispatchEvent(new DragEvent('dragover', at));
        canvas.dispatchEvent(new DragEvent('drop', at));
        for (let i = 0; i < 100 && count() === before; i++) await new Promise((res) => setTimeout(res, 100));
        const made = app.graph.nodes.filter((n) => n.type === 'FlashTexLoadMesh').at(-1);
        for (let i = 0; i < 100; i++) {
          if (String(made.widgets.find((w) => w.name === 'mesh_file').value).endsWith(name)) break;
          await new Promise((res) => setTimeout(res, 100));
        }
        return { before, after: count(), value: made.widgets.find((w) => w.name === 'mesh_file').value };
      }, [bytes, args.drop]);
    }
    if (args.uploadOnly) {
      process.stdout.write(JSON.stringify(result) + '\n');
      return;
    }

    const box = await viewerBox(page);
    result.viewer_box = box;
    await page.screenshot({ path: path.join(args.out, 'viewer_before.png'), clip: box });
    const before = new Set(Object.keys(await history(args.url)));
    const t0 = Date.now();
    await page.evaluate(async () => window.app.queuePrompt(0, 1));
    const done = await waitForIdle(args.url, before, args.timeoutS * 1000);
    result.queue_to_done_s = (Date.now() - t0) / 1000;
    result.prompt = done ? { id: done[0], status: done[1].status } : null;
    result.steps.push('ran');
    await page.waitForTimeout(5000); // the viewer fetches and draws the GLB
    const box2 = await viewerBox(page);
    await page.screenshot({ path: path.join(args.out, 'viewer_after.png'), clip: box2 });
    await page.evaluate(() => {
      const app = window.app;
      app.canvas.ds.scale = 0.6;
      app.canvas.ds.offset = [40, 40];
      app.canvas.setDirty(true, true);
    });
    await page.waitForTimeout(1000);
    await page.screenshot({ path: path.join(args.out, 'graph_after.png') });
    result.page_errors = pageErrors;
  } finally {
    await context.close();
    fs.rmSync(userDir, { recursive: true, force: true });
  }
  process.stdout.write(JSON.stringify(result) + '\n');
}

main().catch((e) => {
  process.stdout.write(JSON.stringify({ fatal: String(e && e.stack ? e.stack : e) }) + '\n');
  process.exit(1);
});
