// A job's recording and its layout opened in a real Lichtblick web build, in Debian's
// Chromium: the check that the layout passes the viewer's own import and gives a first view
// with no set-up. Not part of CI (Lichtblick is built from its source beside the project, which
// takes a long while); the README says how it was run and shows its picture.
//
//   node tests/browser/viewer-check.mjs VIEWER_URL SLURRY_URL TOKEN OUT.png [SETS...]
//
// VIEWER_URL serves Lichtblick's web build (its `web/.webpack`); SLURRY_URL is a `slurry serve`
// started with `--cors-origin VIEWER_URL`; SETS are `KEY=VALUE` overrides of the settling disk.
import { chromium } from "playwright-core";

const [viewer, server, token, out, ...sets] = process.argv.slice(2);
if (!out) {
  console.error("usage: node viewer-check.mjs VIEWER_URL SLURRY_URL TOKEN OUT.png [KEY=VALUE...]");
  process.exit(2);
}
const auth = { Authorization: `Bearer ${token}` };
const call = async (path, opts = {}) => {
  const r = await fetch(`${server}${path}`, { ...opts, headers: { ...auth, ...(opts.headers || {}) } });
  const body = await r.json();
  if (!r.ok) throw new Error(`${path}: ${r.status} ${JSON.stringify(body)}`);
  return body;
};

// The job: the bundled settling disk, with the overrides given.
const scene = await call("/v1/scenarios/settling-disk");
for (const s of sets) {
  const [key, raw] = [s.slice(0, s.indexOf("=")), s.slice(s.indexOf("=") + 1)];
  let value;
  try { value = JSON.parse(raw); } catch { value = raw; }
  const path = key.split(".");
  let cur = scene;
  for (const p of path.slice(0, -1)) cur = cur[p] ??= {};
  cur[path[path.length - 1]] = value;
}
const job = await call("/v1/jobs", {
  method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(scene),
});
let status = job;
while (!["successful", "failed", "dismissed"].includes(status.status)) {
  await new Promise((r) => setTimeout(r, 500));
  status = await call(`/v1/jobs/${job.jobID}`);
}
if (status.status !== "successful") throw new Error(`the job ended ${status.status}`);
const results = await call(`/v1/jobs/${job.jobID}/results`);
const { url, layout } = results.viewer;
console.log(`job ${job.jobID}: ${results.summary.steps} steps; layout ${layout}`);

// The viewer, from the link the service gives (recording and layout), moved to a late time.
const end = results.summary.sim_time;
const at = new Date(Math.round(0.9 * end * 1000)).toISOString();
const link = new URL(results.viewer.lichtblick);
const page_url = `${viewer}/${link.search}&time=${encodeURIComponent(at)}`;
const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  headless: true,
  args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--use-gl=angle", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
});
let failed = false;
try {
  const page = await browser.newPage({ viewport: { width: 1600, height: 1000 } });
  const logs = [];
  page.on("console", (m) => logs.push(`${m.type()}: ${m.text()}`));
  page.on("pageerror", (e) => logs.push(`pageerror: ${e.message}`));
  await page.goto(page_url);
  // The panels the layout names, by their titles: it was installed and selected.
  for (const title of ["Scene", "Log"]) {
    await page.getByText(title, { exact: true }).first().waitFor({ timeout: 120_000 });
  }
  await page.getByText(/Disk \d+: velocity \[m\/s\]/).first().waitFor({ timeout: 60_000 });
  const refused = await page.getByText(/not a valid layout|Failed to load layout|Invalid layout URL/).count();
  if (refused) throw new Error("the viewer refused the layout");
  console.log("the viewer installed the layout: its panels are shown");
  // Time for the recording's messages to arrive and the panels to draw.
  await page.waitForTimeout(15_000);
  await page.screenshot({ path: out });
  console.log(`screenshot ${out}`);
  const errors = logs.filter((l) => l.startsWith("error") || l.startsWith("pageerror"));
  if (errors.length) console.log(`the viewer logged:\n  ${errors.slice(0, 20).join("\n  ")}`);
} catch (e) {
  failed = true;
  console.error(`viewer check failed: ${e.stack || e}`);
  await browser.contexts()[0]?.pages()[0]?.screenshot({ path: out.replace(/\.png$/, "-failed.png") });
} finally {
  await browser.close();
}
process.exit(failed ? 1 : 0);
