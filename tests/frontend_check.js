#!/usr/bin/env node
// Load UI workflows into the real ComfyUI frontend in headless Chromium and report what an artist
// would see: a missing-node dialog, warning toasts, console or page errors beyond those of the bare
// page. Driven by tests/test_frontend.py; prints one JSON object on stdout.
//
//   node tests/frontend_check.js --url http://127.0.0.1:PORT [--widgets TYPE,TYPE|all]
//        [--screenshots DIR] workflow.json ...
//
// playwright-core (npm, .venv/node) drives Debian's /usr/bin/chromium; no browser is downloaded and
// the browser is kept off the network except for the server under test.
'use strict';

const fs = require('fs');
const os = require('os');
const path = require('path');

const REPO = path.resolve(__dirname, '..');
const { chromium } = require(path.join(REPO, '.venv/node/node_modules/playwright-core'));

const CHROMIUM = process.env.FLASHTEX_CHROMIUM || '/usr/bin/chromium';
const BROKEN_TYPE = 'NoSuchNodeXYZ';

function parseArgs(argv) {
  const args = { url: null, widgets: null, screenshots: null, files: [] };
  for (let i = 0; i < argv.length; i++) {
    const a = argv[i];
    if (a === '--url') args.url = argv[++i];
    else if (a === '--widgets') args.widgets = argv[++i];
    else if (a === '--screenshots') args.screenshots = argv[++i];
    else args.files.push(a);
  }
  if (!args.url) throw new Error('--url is required');
  return args;
}

// A workflow with a node type no server has: the frontend must show its missing-node dialog.
function brokenWorkflow() {
  return {
    last_node_id: 2,
    last_link_id: 0,
    nodes: [
      {
        id: 1, type: BROKEN_TYPE, pos: [100, 100], size: [300, 100], flags: {}, order: 0, mode: 0,
        inputs: [], outputs: [], properties: {}, widgets_values: [1]
      },
      {
        id: 2, type: 'Note', pos: [100, 300], size: [300, 100], flags: {}, order: 1, mode: 0,
        inputs: [], outputs: [], properties: {}, widgets_values: ['negative control']
      }
    ],
    links: [],
    groups: [],
    config: {},
    extra: {},
    version: 0.4
  };
}

// A workflow the frontend's schema check (zod) rejects: no "version". It must raise a warning toast.
function unversionedWorkflow() {
  const wf = brokenWorkflow();
  wf.nodes = wf.nodes.filter((n) => n.type === 'Note');
  delete wf.version;
  return wf;
}

// A key for an error that ignores what changes between runs. Connections the server's CSP
// blocks (ComfyUI with --disable-api-nodes allows only 'self'; the frontend asks the node
// registry api.comfy.org about every node type it loads) are keyed by origin, so one seen on the
// bare page covers later ones.
function errorKey(e) {
  const csp = /Connecting to '([a-z]+:\/\/[^/']+)[^']*' violates the following Content Security Policy/.exec(e.text);
  if (csp) return `csp|${csp[1]}`;
  return `${e.kind}|${e.text.split('\n')[0].replace(/:\d+:\d+/g, '')}|${e.url || ''}`;
}

// Whether the server will open the template browser on this first visit (useWorkflowPersistence:
// Comfy.TutorialCompleted unset -> Comfy.BrowseTemplates).
async function expectTemplateBrowser(url) {
  try {
    const r = await fetch(new URL('/api/settings/Comfy.TutorialCompleted', url));
    return !(r.ok && (await r.json()) === true);
  } catch (e) {
    return true;
  }
}

async function openDialogs(page) {
  return page.evaluate(() =>
    Array.from(document.querySelectorAll('.p-dialog'))
      .filter((d) => d.offsetParent !== null || d.getClientRects().length > 0)
      .map((d) => d.innerText.trim().slice(0, 400))
  );
}

// The missing-node dialog (dialogService.showLoadWorkflowWarning): its list has the class
// comfy-missing-nodes; the header reads "This workflow has missing nodes".
async function missingNodesDialog(page) {
  return page.evaluate(() => {
    const list = document.querySelector('.p-dialog .comfy-missing-nodes');
    const dialog = Array.from(document.querySelectorAll('.p-dialog')).find(
      (d) => d.querySelector('.comfy-missing-nodes') || /missing nodes|missing node types/i.test(d.innerText)
    );
    if (!list && !dialog) return null;
    return {
      text: (dialog || list).innerText.trim().slice(0, 600),
      items: list ? Array.from(list.children).map((c) => c.innerText.trim()) : []
    };
  });
}

async function closeDialogs(page) {
  for (let round = 0; round < 5; round++) {
    const open = await openDialogs(page);
    if (!open.length) return true;
    // PrimeVue's close button, or (headless dialogs such as the template browser) a button
    // showing a times/x icon.
    const clicked = await page.evaluate(() => {
      const buttons = Array.from(document.querySelectorAll('.p-dialog button')).filter(
        (b) =>
          b.matches('.p-dialog-close-button, [aria-label="Close"], [aria-label="close"]') ||
          b.querySelector('.pi-times, [class*="lucide--x"]')
      );
      buttons.forEach((b) => b.click());
      return buttons.length;
    });
    if (!clicked) await page.keyboard.press('Escape');
    await page.waitForTimeout(300);
  }
  return (await openDialogs(page)).length === 0;
}

async function toasts(page) {
  return page.evaluate(() =>
    Array.from(document.querySelectorAll('.p-toast-message')).map((t) => {
      const sev = Array.from(t.classList).find((c) => /^p-toast-message-(info|success|warn|error|secondary|contrast)$/.test(c));
      return { severity: sev ? sev.replace('p-toast-message-', '') : 'unknown', text: t.innerText.trim().slice(0, 600) };
    })
  );
}

async function clearToasts(page) {
  await page.evaluate(() => {
    document.querySelectorAll('.p-toast-message .p-toast-close-button').forEach((b) => b.click());
  });
}

// Load one workflow as the app's "open workflow" does and collect what the artist would see.
async function loadWorkflow(page, name, graph, waitForDialogMs) {
  const loadError = await page.evaluate(
    async ([graphData, wfName]) => {
      try {
        await window.app.loadGraphData(graphData, true, true, wfName);
        return null;
      } catch (e) {
        return String(e && e.stack ? e.stack : e);
      }
    },
    [graph, name]
  );
  let dialog = null;
  const deadline = Date.now() + waitForDialogMs;
  do {
    await page.waitForTimeout(150);
    dialog = await missingNodesDialog(page);
  } while (!dialog && Date.now() < deadline);
  const state = await page.evaluate(async () => {
    const app = window.app;
    const LG = window.LiteGraph;
    const nodes = app.graph.nodes;
    const unregistered = nodes
      .filter((n) => !(n.type in LG.registered_node_types) || n.has_errors)
      .map((n) => n.type);
    let prompt = null;
    let promptError = null;
    try {
      prompt = (await app.graphToPrompt()).output;
    } catch (e) {
      promptError = String(e);
    }
    const widgets = {};
    for (const n of nodes) {
      widgets[n.id] = (n.widgets || []).map((w) => ({ name: w.name, type: w.type, value: w.value ?? null }));
    }
    return { node_count: nodes.length, link_count: app.graph.links.size ?? Object.keys(app.graph.links).length,
      unregistered, prompt, prompt_error: promptError, widgets, serialized: app.graph.serialize() };
  });
  return { load_error: loadError, missing_nodes_dialog: dialog, other_dialogs: [], ...state };
}

async function widgetLayouts(page, types) {
  return page.evaluate((wanted) => {
    const LG = window.LiteGraph;
    const names = wanted === 'all' ? Object.keys(LG.registered_node_types) : wanted.split(',');
    const out = {};
    for (const type of names) {
      try {
        const node = LG.createNode(type);
        if (!node) {
          out[type] = null;
          continue;
        }
        out[type] = (node.widgets || []).map((w) => ({ name: w.name, type: w.type, serialize: w.serialize !== false }));
      } catch (e) {
        out[type] = { error: String(e) };
      }
    }
    return out;
  }, types);
}

// Debian's Chromium, headless, kept off the network: without the background-networking flags it
// keeps trying hosts this machine cannot reach.
async function launch(userDir) {
  return chromium.launchPersistentContext(userDir, {
    executablePath: CHROMIUM,
    headless: true,
    viewport: { width: 1600, height: 1000 },
    args: [
      '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
      '--disable-component-update', '--disable-sync', '--disable-default-apps', '--no-default-browser-check'
    ]
  });
}

async function main() {
  const args = parseArgs(process.argv.slice(2));
  const t0 = Date.now();
  const userDir = fs.mkdtempSync(path.join(os.tmpdir(), 'flashtex-chromium-'));
  const result = { url: args.url, chromium: CHROMIUM, baseline: {}, negative_control: null, workflows: [] };
  const context = await launch(userDir);
  try {
    // Only the server under test: anything else (CDNs, telemetry) is answered locally.
    const origin = new URL(args.url).origin;
    const blocked = new Set();
    await context.route('**/*', (route) => {
      const u = route.request().url();
      if (u.startsWith(origin) || u.startsWith('data:') || u.startsWith('blob:')) return route.continue();
      blocked.add(new URL(u).origin);
      return route.abort('blockedbyclient');
    });
    const page = context.pages()[0] || (await context.newPage());
    let errors = [];
    page.on('console', (m) => {
      if (m.type() === 'error') errors.push({ kind: 'console', text: m.text(), url: (m.location() || {}).url || '' });
    });
    page.on('pageerror', (e) => errors.push({ kind: 'pageerror', text: String(e && e.stack ? e.stack : e), url: '' }));

    const templates = await expectTemplateBrowser(args.url);
    result.baseline.expected_template_browser = templates;
    await page.goto(args.url, { waitUntil: 'load', timeout: 30000 });
    await page.waitForFunction(
      () => window.app && window.app.graph && window.LiteGraph && document.querySelector('canvas#graph-canvas'),
      null,
      { timeout: 30000 }
    );
    // The first visit opens the template browser a moment after the app is up: wait for it.
    const until = Date.now() + (templates ? 20000 : 1000);
    do {
      await page.waitForTimeout(250);
    } while (Date.now() < until && !(templates && (await openDialogs(page)).length));
    await page.waitForTimeout(300);
    result.baseline.dialogs_on_load = await openDialogs(page);
    result.baseline.dialogs_closed = await closeDialogs(page);
    // A returning user's bare page shows the frontend's default graph (core nodes only): load it
    // too, so the baseline holds what any graph load logs (the blocked node-registry lookups).
    result.baseline.default_graph_error = await page.evaluate(async () => {
      try {
        await window.app.loadGraphData();
        return null;
      } catch (e) {
        return String(e);
      }
    });
    await page.waitForTimeout(1000);
    result.baseline.dialogs_after_default_graph = await openDialogs(page);
    await closeDialogs(page);
    result.baseline.toasts = await toasts(page);
    await clearToasts(page);
    await page.waitForTimeout(300);
    result.baseline.errors = errors;
    result.load_ms = Date.now() - t0;
    const baselineKeys = new Set(errors.map(errorKey));
    const shoot = async (name) => {
      if (args.screenshots) {
        fs.mkdirSync(args.screenshots, { recursive: true });
        await page.screenshot({ path: path.join(args.screenshots, `${name}.png`) });
      }
    };

    // Negative control first: the detection must fire on a workflow with an unknown node type.
    errors = [];
    const neg = await loadWorkflow(page, 'negative_control', brokenWorkflow(), 8000);
    await shoot('negative_control');
    neg.errors = errors;
    neg.dialog_closed = await closeDialogs(page);
    await clearToasts(page);
    delete neg.serialized;
    result.negative_control = neg;
    // Second control: the toast detection must see the schema warning.
    const toastControl = await loadWorkflow(page, 'toast_control', unversionedWorkflow(), 0);
    await page.waitForTimeout(500);
    result.toast_control = { toasts: await toasts(page), load_error: toastControl.load_error };
    await closeDialogs(page);
    await clearToasts(page);

    for (const file of args.files) {
      errors = [];
      const graph = JSON.parse(fs.readFileSync(file, 'utf8'));
      const name = path.basename(file, '.json');
      const r = await loadWorkflow(page, name, graph, 1500);
      await page.waitForTimeout(300);
      r.file = file;
      r.toasts = await toasts(page);
      r.errors = errors;
      r.new_errors = errors.filter((e) => !baselineKeys.has(errorKey(e)));
      await shoot(name);
      r.other_dialogs = await openDialogs(page);
      await closeDialogs(page);
      await clearToasts(page);
      result.workflows.push(r);
    }
    if (args.widgets) result.widgets = await widgetLayouts(page, args.widgets);
    result.blocked_origins = Array.from(blocked);
  } finally {
    await context.close();
    fs.rmSync(userDir, { recursive: true, force: true });
  }
  result.total_ms = Date.now() - t0;
  process.stdout.write(JSON.stringify(result) + '\n');
}

module.exports = { launch, openDialogs, closeDialogs, toasts, clearToasts, expectTemplateBrowser };

if (require.main === module) {
  main().catch((e) => {
    process.stdout.write(JSON.stringify({ fatal: String(e && e.stack ? e.stack : e) }) + '\n');
    process.exit(1);
  });
}
