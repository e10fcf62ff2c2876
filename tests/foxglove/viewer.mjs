// omnifuzz's data in the real viewer: Foxglove Studio 1.48 (the open-source app, as
// published in @foxglove/studio-base) served from localhost and rendered in headless
// Chromium, with the shipped layout (docs/foxglove-layout.json), on a recorded run.mcap
// or on `omnifuzz view`'s live stream. Takes a screenshot and reports which panels show
// and what the app complained of.
//
//   node viewer.mjs mcap FILE LAYOUT SHOT.png [SECONDS]
//   node viewer.mjs live ws://HOST:PORT LAYOUT SHOT.png [SECONDS]
//
// SECONDS (default 60) bounds each wait: for the source to open, for the playback, for the
// Problems tab; each is ended by what the page shows, not by the clock.
//
// Prints one JSON object; exits 1 when a panel of the layout is missing or the app names a
// problem with a topic. Driven by tests/foxglove_checks.rs.

import { createReadStream, readFileSync, statSync } from "node:fs";
import { createServer } from "node:http";
import { createRequire } from "node:module";
import path from "node:path";

import { launch } from "./browser.mjs";

const require = createRequire(import.meta.url);
const studio = path.dirname(require.resolve("@foxglove/studio-base/package.json"));
const react = path.dirname(require.resolve("react/package.json"));
const reactDom = path.dirname(require.resolve("react-dom/package.json"));

const [mode, source, layoutFile, shot, secs] = process.argv.slice(2);
if (!["mcap", "live"].includes(mode) || !source || !layoutFile || !shot) {
  console.error("usage: node viewer.mjs mcap FILE|live URL LAYOUT SHOT.png [SECONDS]");
  process.exit(2);
}
const layout = JSON.parse(readFileSync(layoutFile, "utf8"));

// The host page: what Studio's own web entry point does — React, the app bundle, the
// data sources, one layout storage holding the shipped layout.
const HOST = `<!DOCTYPE html><html><head><meta charset="utf-8"><title>omnifuzz in Foxglove Studio</title>
<style>html,body,#root{margin:0;height:100%;width:100%}</style></head><body><div id="root"></div>
<script src="/react/umd/react.production.min.js"></script>
<script src="/react-dom/umd/react-dom.production.min.js"></script>
<script>window["react"] = React; window["react-dom"] = ReactDOM;</script>
<script src="/studio/assets/index.js"></script>
<script src="/host.js"></script></body></html>`;

const HOST_JS = `
(async () => {
  const layout = await (await fetch("/layout.json")).json();
  const stored = {
    id: "omnifuzz", name: "omnifuzz", permission: "CREATOR_WRITE",
    baseline: { data: layout, savedAt: new Date().toISOString() }, working: undefined, syncInfo: undefined,
  };
  const layouts = new Map([[stored.id, stored]]);
  const layoutStorage = {
    list: async () => [...layouts.values()],
    get: async (_ns, id) => layouts.get(id),
    put: async (_ns, l) => { layouts.set(l.id, l); return l; },
    delete: async (_ns, id) => { layouts.delete(id); },
    importLayouts: async () => {},
    migrateUnnamespacedLayouts: async () => {},
  };
  const settings = new Map();
  const appConfiguration = {
    get: (k) => settings.get(k),
    set: async (k, v) => { settings.set(k, v); },
    addChangeListener: () => {},
    removeChangeListener: () => {},
  };
  await self.initI18n();
  const dataSources = [
    new self.FoxgloveWebSocketDataSourceFactory(),
    new self.RemoteDataSourceFactory(),
    new self.McapLocalDataSourceFactory(),
  ];
  ReactDOM.render(
    React.createElement(self.App, {
      deepLinks: [window.location.href], appConfiguration, dataSources, layoutStorage,
      extensionLoaders: [], enableLaunchPreferenceScreen: false, enableGlobalCss: true,
    }),
    document.getElementById("root"),
  );
})().catch((e) => { console.error("host: " + e.stack); });
`;

function serveFile(req, res, file, type) {
  let size;
  try {
    size = statSync(file).size;
  } catch {
    res.writeHead(404).end();
    return;
  }
  const headers = { "content-type": type, "accept-ranges": "bytes", "access-control-allow-origin": "*" };
  const range = /bytes=(\d+)-(\d*)/.exec(req.headers.range ?? "");
  if (range) {
    const start = Number(range[1]);
    const end = range[2] ? Number(range[2]) : size - 1;
    res.writeHead(206, { ...headers, "content-range": `bytes ${start}-${end}/${size}`, "content-length": end - start + 1 });
    if (req.method === "HEAD") return res.end();
    createReadStream(file, { start, end }).pipe(res);
    return;
  }
  res.writeHead(200, { ...headers, "content-length": size });
  if (req.method === "HEAD") return res.end();
  createReadStream(file).pipe(res);
}

const types = { ".js": "text/javascript", ".wasm": "application/wasm", ".png": "image/png", ".ttf": "font/ttf", ".json": "application/json" };
const server = createServer((req, res) => {
  const url = new URL(req.url, "http://localhost");
  const p = decodeURIComponent(url.pathname);
  const under = (root, prefix) => path.join(root, path.normalize(p.slice(prefix.length)).replace(/^(\.\.[/\\])+/, ""));
  if (p === "/" || p === "/index.html") return res.writeHead(200, { "content-type": "text/html" }).end(HOST);
  if (p === "/host.js") return res.writeHead(200, { "content-type": "text/javascript" }).end(HOST_JS);
  if (p === "/layout.json") return res.writeHead(200, { "content-type": "application/json" }).end(JSON.stringify(layout));
  if (p === "/run.mcap" && mode === "mcap") return serveFile(req, res, source, "application/octet-stream");
  for (const [prefix, root] of [["/studio/", studio], ["/react/", react], ["/react-dom/", reactDom]]) {
    if (p.startsWith(prefix)) {
      const f = under(root, prefix);
      return serveFile(req, res, f, types[path.extname(f)] ?? "application/octet-stream");
    }
  }
  res.writeHead(404).end();
});
await new Promise((r) => server.listen(0, "127.0.0.1", r));
const base = `http://127.0.0.1:${server.address().port}`;
const query =
  mode === "mcap"
    ? `ds=remote-file&ds.url=${encodeURIComponent(`${base}/run.mcap`)}&layoutId=omnifuzz`
    : `ds=foxglove-websocket&ds.url=${encodeURIComponent(source)}&layoutId=omnifuzz`;

// The longest the app may take for each thing it is waited for (the source opening, the
// playback, the Problems tab); a wait that runs out is a failure naming what did not happen.
const limit = Number(secs ?? 60) * 1000;
const waits = [];
const browser = await launch();
const logs = [];
let out;
try {
  const page = await browser.newPage({ viewport: { width: 1600, height: 900 } });
  page.on("console", (m) => logs.push(`${m.type()}: ${m.text()}`.slice(0, 400)));
  page.on("pageerror", (e) => logs.push(`pageerror: ${e.message}`.slice(0, 400)));
  await page.goto(`${base}/?${query}`, { waitUntil: "load" });
  // The app loads, the source opens, the panels subscribe and draw: each waited for by what
  // the page shows, not by a fixed time (a 14 MiB file on a busy machine takes longer than
  // on an idle one). A source that fails says so in the page, which ends the wait. Polled
  // once a second on textContent, which needs no layout: innerText every 250 ms slowed the
  // playback it waits for to a crawl.
  const waitFor = (what, fn, arg) =>
    page
      .waitForFunction(fn, arg, { timeout: limit, polling: 1000 })
      .then(() => true)
      .catch(() => {
        waits.push(`${what} did not happen within ${limit / 1000} s`);
        return false;
      });
  const shows = (want) => {
    const text = document.body.textContent;
    return want.every((w) => text.includes(w)) || /Error initializing|Connection failed/i.test(text);
  };
  // Open: the topic list shows the schemas (a live source advertises them before its
  // first message). A file's player is ready when the raw messages panel shows the first
  // message (a Space before then is ignored).
  const opened = mode === "mcap" ? ["foxglove.SceneUpdate", "omnifuzz.Cycle @"] : ["foxglove.SceneUpdate"];
  await waitFor(`the source to open (the page to show ${opened.map((w) => `"${w}"`).join(" and ")})`, shows, opened);
  // Said on stderr, so a test can start the run it watches only now.
  console.error("viewer: the source is open");
  if (mode === "live") await waitFor(`a message of the run (the page to show "omnifuzz.Cycle @")`, shows, ["omnifuzz.Cycle @"]);
  if (mode === "mcap") await page.keyboard.press("Space").catch(() => {});
  // Two seconds of the run through the raw messages panel (played, or live), so the
  // screenshot shows it under way.
  await waitFor(
    "two seconds of the run",
    () => {
      const m = /omnifuzz\.Cycle @\s*(\d+(?:\.\d+)?)\s*sec/.exec(document.body.textContent);
      if (!m) return false;
      window.__firstStamp ??= Number(m[1]);
      return Number(m[1]) - window.__firstStamp >= 2;
    },
    undefined,
  );
  if (mode === "mcap") await page.keyboard.press("Space").catch(() => {});
  await page.screenshot({ path: shot });
  out = await page.evaluate(() => {
    const text = document.body.innerText;
    const canvases = [...document.querySelectorAll("canvas")].map((c) => [c.width, c.height]);
    return { text: text.slice(0, 6000), canvases };
  });
  // The data source's Problems tab: what the app could not read (a schema it refused, a
  // message it could not decode) is listed there.
  await page.getByRole("tab", { name: "Problems" }).click();
  await waitFor(
    "the Problems tab to show",
    () => {
      const panel = document.querySelector('[role="tabpanel"]') ?? document.body;
      return /No problems found|Error|Warn/i.test(panel.innerText);
    },
    undefined,
  );
  out.problems = await page.evaluate(() => {
    const panel = document.querySelector('[role="tabpanel"]') ?? document.body;
    return panel.innerText;
  });
} finally {
  await browser.close();
  server.close();
}
const want = { "3D": /\b3D\b/, "fuzzy plot": /fuzzy outputs/, "hops plot": /hops, ns/, "raw messages": /\/omnifuzz\/cycle/ };
const panels = Object.fromEntries(Object.entries(want).map(([k, re]) => [k, re.test(out.text)]));
// The Problems tab either says it found none or lists them above the panels' text.
const clean = /No problems found/.test(out.problems);
const problems = clean ? [] : [out.problems.split("Problems\n")[1]?.slice(0, 600) ?? out.problems.slice(0, 600)];
const failures = [];
for (const [k, ok] of Object.entries(panels)) if (!ok) failures.push(`the ${k} panel is not shown`);
for (const p of problems) failures.push(`the Problems tab lists: ${p}`);
for (const w of waits) failures.push(w);
const report = { ok: failures.length === 0, failures, panels, problems, canvases: out.canvases, text: out.text.slice(0, 1500), logs: logs.slice(0, 40) };
console.log(JSON.stringify(report, null, 1));
process.exit(report.ok ? 0 : 1);
