// The dashboard in a real browser: Debian's Chromium, driven by playwright-core, against a
// running `slurry serve`. It submits a job from the page and checks that the page lists it,
// that its progress moves, and that it ends with a download link whose file is an MCAP
// recording; then runs a small sweep and waits for its plot and table, and cancels a running
// job. It fails on any error the page logs (a content-security-policy violation is one) and on
// any request to another origin.
//
//   node tests/browser/dashboard.mjs BASE_URL TOKEN SCREENSHOT.png
import { chromium } from "playwright-core";

const [base, token, shot] = process.argv.slice(2);
if (!base || !shot) {
  console.error("usage: node dashboard.mjs BASE_URL TOKEN SCREENSHOT.png");
  process.exit(2);
}
const origin = new URL(base).origin;
const minutes = (m) => m * 60_000;

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
  headless: true,
  args: [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
  ],
});
const problems = [];
let failed = false;
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 1000 } });
  page.on("console", (m) => { if (m.type() === "error") problems.push(`console: ${m.text()}`); });
  page.on("pageerror", (e) => problems.push(`page error: ${e.message}`));
  page.on("request", (r) => {
    const u = new URL(r.url());
    if (u.protocol.startsWith("http") && u.origin !== origin) problems.push(`request to ${r.url()}`);
  });

  await page.goto(`${base}/#token=${encodeURIComponent(token)}`);
  await page.locator("#connection", { hasText: "signed in" }).waitFor({ timeout: 20_000 });
  // The token left the address bar.
  if (page.url().includes("token=")) throw new Error(`the token stayed in the URL: ${page.url()}`);

  // A job submitted from the page, with overrides.
  await page.selectOption("#scenario", "settling-disk");
  await page.fill("#overrides", "time.duration=0.4\noutput.every=10");
  await page.click("#submit");
  await page.locator("#submit-result", { hasText: "queued" }).waitFor({ timeout: 20_000 });
  const id = (await page.textContent("#submit-result")).match(/queued ([0-9a-f-]{36})/)[1];
  const row = page.locator(`tr.job[data-id="${id}"]`);
  await row.waitFor({ timeout: 10_000 });
  console.log(`job ${id} listed`);

  // Its progress, as the page shows it, until it ends.
  const seen = [];
  const until = Date.now() + minutes(4);
  let status = "";
  while (Date.now() < until) {
    status = await row.getAttribute("data-status");
    const p = Number(await row.getAttribute("data-progress"));
    if (seen[seen.length - 1] !== p) seen.push(p);
    if (["successful", "failed", "dismissed"].includes(status)) break;
    await page.waitForTimeout(100);
  }
  console.log(`progress seen: ${seen.join(" ")}; ${status}`);
  if (status !== "successful") throw new Error(`the job ended ${status}`);
  const between = seen.filter((p) => p > 0 && p < 100);
  if (between.length < 2) throw new Error(`the progress did not move: ${seen.join(" ")}`);
  for (let k = 1; k < seen.length; k++) {
    if (seen[k] < seen[k - 1]) throw new Error(`the progress went back: ${seen.join(" ")}`);
  }

  // The download link: a signed URL, so it needs no token; the file is an MCAP recording.
  const link = row.locator("a.download");
  await link.waitFor({ timeout: 20_000 });
  const href = await link.getAttribute("href");
  const file = await page.request.get(href);
  const head = Buffer.from(await file.body()).subarray(0, 8);
  if (file.status() !== 200 || head.toString("latin1") !== "\x89MCAP0\r\n") {
    throw new Error(`${href}: ${file.status()}, starts ${JSON.stringify(head.toString("latin1"))}`);
  }
  const viewer = await row.locator("a.viewer").getAttribute("href");
  if (!viewer.includes("layoutUrl=")) throw new Error(`the viewer link has no layout: ${viewer}`);
  console.log(`download ok (${(await file.body()).length} bytes)`);

  // A sweep: two collision operators on the Poiseuille channel, its plot and table.
  await page.selectOption("#sweep-scenario", "poiseuille-channel");
  await page.fill("#sweep-vary", "fluid.collision=bgk,trt");
  await page.click("#sweep-submit");
  await page.locator("#sweep-result", { hasText: "2 points" }).waitFor({ timeout: 20_000 });
  const plot = page.locator(".sweep img.tradeoff");
  await plot.waitFor({ timeout: minutes(4) });
  await page.waitForFunction(() => document.querySelector(".sweep img.tradeoff")?.naturalWidth > 0);
  const points = await page.locator(".sweep table.report tbody tr").count();
  if (points !== 2) throw new Error(`the sweep's table has ${points} rows, not 2`);
  console.log("sweep plot and table shown");

  // A running job cancelled from its row.
  await page.fill("#overrides", "time.duration=5");
  await page.click("#submit");
  await page.locator("#submit-result", { hasText: "queued" }).waitFor({ timeout: 20_000 });
  const long = (await page.textContent("#submit-result")).match(/queued ([0-9a-f-]{36})/)[1];
  const longRow = page.locator(`tr.job[data-id="${long}"]`);
  await page.locator(`tr.job[data-id="${long}"][data-status="running"]`).waitFor({ timeout: minutes(2) });
  await longRow.locator("button.cancel").click();
  await page.locator(`tr.job[data-id="${long}"][data-status="dismissed"]`).waitFor({ timeout: minutes(1) });
  console.log("cancelled from the page");

  // The job that finished, back in view for the picture.
  await page.evaluate(() => window.scrollTo(0, 0));
  await page.screenshot({ path: shot, fullPage: true });
  console.log(`screenshot ${shot}`);
} catch (e) {
  failed = true;
  console.error(`dashboard test failed: ${e.stack || e}`);
} finally {
  await browser.close();
}
if (problems.length) {
  console.error(`the page reported:\n  ${problems.join("\n  ")}`);
  failed = true;
}
process.exit(failed ? 1 : 0);
