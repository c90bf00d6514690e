// Drive skin2gltf's HTML preview page (`skin2gltf preview RIG -o rig.html`) in headless Chromium,
// the way a person would: open it from file://, wait for it, scrub, choose, press keys, and take
// snapshots of its 3D view. Everything the page says (console, page errors) and asks for
// (network requests) is recorded.
//
// Usage: node page.mjs JOB.json
//   JOB = {"chromium": "/usr/bin/chromium-headless-shell",
//          "pages": [{"file": "/abs/rig.html", "query": "?a=b", "size": [320, 240],
//                     "allow": ["/abs/rig.glb", "/abs/dir/"],  // what it may read besides itself
//                                                       // (a name ending in / allows a folder)
//                     "steps": [STEP, ...]}, ...]}
//   STEP (each gives one entry of the page's "results", in order):
//     {"do": "setClip", "clip": NAME|INDEX}   {"do": "seek", "time": S}
//     {"do": "setMode", "mode": M}            {"do": "setJoint", "joint": NAME|INDEX|null}
//     {"do": "call", "fn": NAME, "args": [...]}   any function of window.skin2gltf
//     {"do": "snapshot", "png": "/abs/out.png"}   the 3D view alone -> {"png", "width", "height"}
//     {"do": "clips"}   {"do": "state"}    -> the page's state and its controls' (see stateOf)
//     {"do": "key", "key": "Space"|"ArrowLeft"|...}   a real key press on the page
//     {"do": "drag", "to": FRACTION}   drag #timeline's thumb with the mouse to FRACTION (0..1)
//                                      of the slider's width; -> the state after it
//     {"do": "select", "selector": "#clip", "value": V}   choose an option, as a user does
//     {"do": "click", "selector": "#play"}   {"do": "wait", "ms": N}
//     {"do": "blur"}   take the focus from the control that has it (keys then go to the page)
//   A step may carry any other field (e.g. "name"), which is ignored.
// Prints {"version": chromium's, "webgl2": bool, "pages": [{"file", "ready": true | "error ...",
//   "console": [{"type", "text", "url"}], "pageErrors": [...], "requests": [url, ...],
//   "forbidden": [url, ...], "results": [...], "error": "the step that failed and why",
//   "ms": wall-clock milliseconds the page took}], "launchMs": the browser's start}.
//   "flags": [...] (optional) more Chromium switches for the job's browser;
//   "tabs": N (optional, 3 by default) pages open at once.
// One browser for every page of the job (a launch costs about a second).
import fs from 'node:fs';
import path from 'node:path';
import { pathToFileURL } from 'node:url';
import puppeteer from 'puppeteer-core';

const ARGS = [
  '--use-angle=swiftshader', '--enable-unsafe-swiftshader', // WebGL2 on the CPU
  '--no-sandbox', '--disable-gpu-sandbox', // root in a container: no user namespaces
  '--disable-dev-shm-usage', // small /dev/shm in containers
  '--no-first-run', '--no-default-browser-check', '--disable-extensions',
  '--disable-background-timer-throttling', '--disable-renderer-backgrounding',
  '--hide-scrollbars', '--mute-audio',
];
const APPEAR_TIMEOUT_MS = 20000; // window.skin2gltf appears once the module script has run

function allowedUrl(url, own) {
  if (url.startsWith('data:') || url.startsWith('blob:')) return true;
  const bare = url.split('#')[0].split('?')[0];
  return own.has(bare) || [...own].some((u) => u.endsWith('/') && bare.startsWith(u));
}

async function webgl2(page) {
  return page.evaluate(() => !!document.createElement('canvas').getContext('webgl2'));
}

async function stateOf(page) {
  return page.evaluate(() => {
    const s = window.skin2gltf;
    const el = (id) => document.getElementById(id);
    const options = (id) => (el(id) ? [...el(id).options].map((o) => o.text) : null);
    const tl = el('timeline');
    const canvas = el('view');
    return {
      clips: s.clips(), clip: s.clip(), duration: s.duration(), time: s.time(),
      playing: s.playing(), speed: s.speed(), modes: s.modes(), mode: s.mode(),
      joint: s.joint(), camera: s.camera(),
      timeline: tl ? { value: Number(tl.value), min: Number(tl.min), max: Number(tl.max),
        step: tl.step, type: tl.type } : null,
      timeText: el('time') ? el('time').textContent : null,
      clipOptions: options('clip'), modeOptions: options('mode'),
      canvas: canvas ? { width: canvas.width, height: canvas.height } : null,
      controls: Object.fromEntries(['play', 'timeline', 'time', 'speed', 'clip', 'mode']
        .map((id) => [id, el(id) ? el(id).tagName.toLowerCase() : null])),
    };
  });
}

async function call(page, fn, args) {
  return page.evaluate(async (fn, args) => {
    const s = window.skin2gltf;
    if (typeof s[fn] !== 'function') throw new Error(`window.skin2gltf.${fn} is not a function`);
    const out = await s[fn](...args);
    return out === undefined ? null : out;
  }, fn, args);
}

async function snapshot(page, png) {
  const url = await call(page, 'snapshot', []);
  const prefix = 'data:image/png;base64,';
  if (typeof url !== 'string' || !url.startsWith(prefix)) {
    throw new Error(`snapshot() gave ${String(url).slice(0, 40)}..., not a PNG data: URL`);
  }
  const bytes = Buffer.from(url.slice(prefix.length), 'base64');
  fs.writeFileSync(png, bytes);
  // IHDR: width and height, big-endian, at bytes 16 and 20.
  return { png, width: bytes.readUInt32BE(16), height: bytes.readUInt32BE(20) };
}

async function drag(page, fraction) {
  const box = await (await page.$('#timeline')).boundingBox();
  if (!box) throw new Error('#timeline is not visible');
  const y = box.y + box.height / 2;
  const before = await page.$eval('#timeline', (e) => (e.value - e.min) / ((e.max - e.min) || 1));
  // Grab the thumb where it is, then move it in small steps, as a hand does.
  await page.mouse.move(box.x + 8 + before * (box.width - 16), y);
  await page.mouse.down();
  const x = box.x + fraction * box.width;
  await page.mouse.move(x, y, { steps: 8 });
  await page.mouse.up();
  return stateOf(page);
}

const STEPS = {
  setClip: (page, s) => call(page, 'setClip', [s.clip]),
  seek: (page, s) => call(page, 'seek', [s.time]),
  setMode: (page, s) => call(page, 'setMode', [s.mode]),
  setJoint: (page, s) => call(page, 'setJoint', [s.joint ?? null]),
  call: (page, s) => call(page, s.fn, s.args || []),
  snapshot: (page, s) => snapshot(page, s.png),
  clips: (page) => call(page, 'clips', []),
  state: (page) => stateOf(page),
  key: async (page, s) => { await page.keyboard.press(s.key); return stateOf(page); },
  drag: (page, s) => drag(page, s.to),
  select: async (page, s) => { await page.select(s.selector, String(s.value)); return stateOf(page); },
  click: async (page, s) => { await page.click(s.selector); return stateOf(page); },
  blur: async (page) => { await page.evaluate(() => document.activeElement && document.activeElement.blur()); return null; },
  wait: async (page, s) => { await new Promise((r) => setTimeout(r, s.ms)); return stateOf(page); },
};

async function waitReady(page) {
  await page.waitForFunction(() => Boolean(window.skin2gltf && window.skin2gltf.ready),
    { timeout: APPEAR_TIMEOUT_MS });
  return page.evaluate(() => Promise.resolve(window.skin2gltf.ready).then(
    () => true, (e) => `ready rejected: ${e && e.message ? e.message : e}`));
}

async function runPage(browser, job) {
  const file = path.resolve(job.file);
  const own = new Set([file, ...(job.allow || []).map((p) => path.resolve(p))]
    .map((p) => pathToFileURL(p).href)
    .concat((job.allow || []).filter((p) => p.endsWith('/')).map((p) => pathToFileURL(p).href)));
  const started = Date.now();
  const out = { file, ready: null, console: [], pageErrors: [], requests: [], forbidden: [],
    results: [] };
  const page = await browser.newPage();
  page.on('console', (m) => out.console.push({ type: m.type(), text: m.text(),
    url: m.location() ? m.location().url || null : null }));
  page.on('pageerror', (e) => out.pageErrors.push(String(e && e.message ? e.message : e)));
  page.on('request', (r) => {
    out.requests.push(r.url());
    if (!allowedUrl(r.url(), own)) out.forbidden.push(r.url());
  });
  page.on('requestfailed', (r) => out.console.push({ type: 'requestfailed',
    text: `${r.url()}: ${r.failure() ? r.failure().errorText : ''}`, url: r.url() }));
  const [w, h] = job.size || [320, 240];
  await page.setViewport({ width: w, height: h, deviceScaleFactor: 1 });
  let step = 'open';
  try {
    await page.goto(pathToFileURL(file).href + (job.query || ''), { waitUntil: 'load' });
    step = 'ready';
    out.ready = await waitReady(page);
    if (out.ready !== true) return out;
    for (const s of job.steps || []) {
      step = JSON.stringify(s);
      if (!STEPS[s.do]) throw new Error(`unknown step ${s.do}`);
      out.results.push(await STEPS[s.do](page, s));
    }
  } catch (e) {
    out.error = `${step}: ${e && e.message ? e.message : e}`;
  } finally {
    await page.close();
    out.ms = Date.now() - started;
  }
  return out;
}

async function main() {
  const job = JSON.parse(fs.readFileSync(process.argv[2], 'utf8'));
  const started = Date.now();
  const browser = await puppeteer.launch({ executablePath: job.chromium, headless: 'shell',
    args: [...ARGS, ...(job.flags || [])], protocolTimeout: 120000 });
  try {
    const probe = await browser.newPage();
    const report = { version: await browser.version(), webgl2: await webgl2(probe), pages: [],
      launchMs: Date.now() - started };
    await probe.close();
    // Pages side by side, in tabs of the one browser: a page waits on its GPU process and on
    // its renderer in turn, so a few at once keep two cores busy.
    const tabs = Math.max(1, job.tabs || 3);
    for (let i = 0; i < job.pages.length; i += tabs) {
      const batch = job.pages.slice(i, i + tabs).map((p) => runPage(browser, p));
      report.pages.push(...(await Promise.all(batch)));
    }
    process.stdout.write(`${JSON.stringify(report)}\n`);
  } finally {
    await browser.close();
  }
}

await main();
