// Where report.html puts things, as a browser lays it out: the page rendered in headless
// Chromium (Debian's, driven by playwright-core) at 1400 px wide, the tops of the verdict,
// the latency table and the first plot, and the page's height, in CSS pixels.
//
//   node page.mjs FILE [SCREENSHOT.png]
//
// Prints one JSON object. Driven by tests/foxglove_checks.rs.

import { pathToFileURL } from "node:url";

import { launch } from "./browser.mjs";

const [file, shot] = process.argv.slice(2);
if (!file) {
  console.error("usage: node page.mjs FILE [SCREENSHOT.png]");
  process.exit(2);
}
const browser = await launch();
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
  await page.goto(pathToFileURL(file).href, { waitUntil: "load" });
  const at = await page.evaluate(() => {
    const top = (el) => (el ? el.getBoundingClientRect().top + window.scrollY : null);
    const pre = [...document.querySelectorAll("pre")].find((p) => p.textContent.includes("latency (µs)"));
    let latency = null;
    if (pre) {
      // The table's own line, not the top of the report it sits in.
      const range = document.createRange();
      const node = [...pre.childNodes].find((n) => n.textContent.includes("latency (µs)"));
      const i = node.textContent.indexOf("latency (µs)");
      range.setStart(node, i);
      range.setEnd(node, i + 1);
      latency = range.getBoundingClientRect().top + window.scrollY;
    }
    const img = document.querySelector("img");
    return {
      height: document.documentElement.scrollHeight,
      verdict: top(document.querySelector(".verdict")),
      latencyTable: latency,
      firstPlot: top(img),
      firstPlotBottom: img ? top(img) + img.getBoundingClientRect().height : null,
      firstPlotName: img?.alt ?? null,
      images: document.querySelectorAll("img").length,
    };
  });
  if (shot) await page.screenshot({ path: shot, clip: { x: 0, y: 0, width: 1400, height: 2000 } });
  console.log(JSON.stringify(at));
} finally {
  await browser.close();
}
