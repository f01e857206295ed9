// A recording and its layout opened in a real viewer: the published core of Foxglove Studio
// (`@foxglove/studio-base` 1.48, its prebuilt bundle, from npm) in Debian's Chromium, driven by
// playwright-core. A small server of its own serves the host page (viewer.html), the bundle,
// and the two files (with HTTP range reads, as the viewer reads a remote recording). It checks
// that the viewer opened the recording (its topics listed) and took the layout with no manual
// set-up: the panels the layout names, with their titles, and the 3D scene's canvas. It fails
// on any error the page throws and on any request to another origin; it saves a screenshot.
//
//   node tests/browser/viewer.mjs RECORDING.mcap LAYOUT.json SCREENSHOT.png
import fs from "node:fs";
import http from "node:http";
import path from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";

const [recording, layout, shot] = process.argv.slice(2);
if (!recording || !layout || !shot) {
  console.error("usage: node viewer.mjs RECORDING.mcap LAYOUT.json SCREENSHOT.png");
  process.exit(2);
}
const here = path.dirname(fileURLToPath(import.meta.url));
const modules = path.join(here, "node_modules");
const files = {
  "/viewer.html": path.join(here, "viewer.html"),
  "/react.js": path.join(modules, "react/umd/react.production.min.js"),
  "/react-dom.js": path.join(modules, "react-dom/umd/react-dom.production.min.js"),
  "/run.mcap": path.resolve(recording),
  "/layout.json": path.resolve(layout),
};
const assets = path.join(modules, "@foxglove/studio-base/assets");
const types = {
  ".html": "text/html", ".js": "text/javascript", ".json": "application/json",
  ".wasm": "application/wasm", ".png": "image/png", ".ttf": "font/ttf",
};
const server = http.createServer((req, res) => {
  const name = decodeURIComponent(new URL(req.url, "http://host").pathname);
  const file = files[name] ??
    (name.startsWith("/assets/") ? path.join(assets, path.basename(name)) : undefined);
  if (!file || !fs.existsSync(file)) {
    res.writeHead(404).end();
    return;
  }
  const size = fs.statSync(file).size;
  const head = { "Content-Type": types[path.extname(file)] ?? "application/octet-stream",
    "Accept-Ranges": "bytes" };
  const range = /^bytes=(\d*)-(\d*)$/.exec(req.headers.range ?? "");
  if (range && (range[1] || range[2])) {
    const start = range[1] ? Number(range[1]) : Math.max(0, size - Number(range[2]));
    const end = range[1] && range[2] ? Math.min(Number(range[2]), size - 1) : size - 1;
    res.writeHead(206, { ...head, "Content-Range": `bytes ${start}-${end}/${size}`,
      "Content-Length": end - start + 1 });
    if (req.method === "HEAD") return res.end();
    fs.createReadStream(file, { start, end }).pipe(res);
  } else {
    res.writeHead(200, { ...head, "Content-Length": size });
    if (req.method === "HEAD") return res.end();
    fs.createReadStream(file).pipe(res);
  }
});
await new Promise((ok) => server.listen(0, "127.0.0.1", ok));
const origin = `http://127.0.0.1:${server.address().port}`;

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  headless: true,
  args: ["--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync"],
});
const problems = [];
let failed = false;
try {
  const page = await browser.newPage({ viewport: { width: 1400, height: 900 } });
  page.on("pageerror", (e) => problems.push(`page error: ${e.message}`));
  page.on("request", (r) => {
    const u = new URL(r.url());
    if (u.protocol.startsWith("http") && u.origin !== origin) problems.push(`request to ${r.url()}`);
  });
  const query = new URLSearchParams({
    ds: "remote-file", "ds.url": `${origin}/run.mcap`, layoutId: "slurry", layout: "/layout.json",
  });
  await page.goto(`${origin}/viewer.html?${query}`);
  const wanted = JSON.parse(fs.readFileSync(layout, "utf8"));
  // The recording opened: its channels are listed by the data source panel.
  for (const topic of ["/fluid/grid", "/scene/particles", "/particles", "/log"]) {
    await page.getByText(topic, { exact: true }).first().waitFor({ timeout: 60_000 });
  }
  // The layout taken as it is: its 3D and Plot panels show their titles (the Log and Raw
  // Messages panels show a filter and a topic there), the scene its canvas.
  const titles = Object.entries(wanted.configById)
    .filter(([id]) => id.startsWith("3D!") || id.startsWith("Plot!"))
    .map(([, c]) => c.foxglovePanelTitle)
    .filter(Boolean);
  if (titles.length < 3) throw new Error(`the layout names ${titles.length} titled panels`);
  for (const title of titles) {
    await page.getByText(title, { exact: true }).first().waitFor({ timeout: 30_000 });
  }
  await page.locator("canvas").first().waitFor({ timeout: 30_000 });
  const hostFailed = await page.evaluate(() => window.hostFailed);
  if (hostFailed) throw new Error(`the host page failed: ${hostFailed}`);
  // Let the scene and the plots draw (a second: headless Chromium's software WebGL has been
  // seen to lose the 3D panel's drawing some seconds after a short recording ended).
  await page.waitForTimeout(Number(process.env.VIEWER_SETTLE_MS ?? 1_000));
  await page.screenshot({ path: shot });
  console.log(`viewer: ${titles.length} panels of the layout shown (${titles.join(", ")}); ${shot}`);
} catch (e) {
  failed = true;
  console.error(`viewer: ${e.message}`);
} finally {
  await browser.close();
  server.close();
}
if (problems.length) {
  console.error(problems.join("\n"));
  failed = true;
}
process.exit(failed ? 1 : 0);
