// Open a forcetune HTML report in headless Chromium (playwright-core), record every request
// the page makes, measure every section and figure, take a full-page screenshot, and print
// what was found as JSON.
//
// usage: node report_browser.cjs NODE_DIR CHROMIUM REPORT.html SCREENSHOT.png FLAGS_JSON
// (FLAGS_JSON: the Chromium flags, a JSON list, from forcetune.report.pdf.CHROMIUM_FLAGS)
"use strict";
const path = require("path");

async function main() {
  const [nodeDir, executablePath, report, screenshot, flags] = process.argv.slice(2);
  const { chromium } = require(path.join(nodeDir, "node_modules", "playwright-core"));
  const browser = await chromium.launch({
    executablePath,
    headless: true,
    chromiumSandbox: false,
    args: JSON.parse(flags),
  });
  const requests = [];
  const failed = [];
  const console_ = [];
  try {
    const context = await browser.newContext({ viewport: { width: 1100, height: 900 } });
    context.on("request", (r) => requests.push(r.url()));
    context.on("requestfailed", (r) => failed.push(r.url()));
    const page = await context.newPage();
    page.on("console", (m) => console_.push(`${m.type()}: ${m.text()}`));
    page.on("pageerror", (e) => console_.push(`pageerror: ${e.message}`));
    const url = "file://" + path.resolve(report);
    await page.goto(url, { waitUntil: "load" });
    const layout = await page.evaluate(() => {
      const box = (el) => {
        const r = el.getBoundingClientRect();
        return { width: r.width, height: r.height };
      };
      return {
        title: document.title,
        scripts: document.querySelectorAll("script").length,
        width: document.documentElement.scrollWidth,
        height: document.documentElement.scrollHeight,
        sections: [...document.querySelectorAll("section")].map((s) => ({
          id: s.id,
          heading: s.querySelector("h2") ? s.querySelector("h2").textContent : null,
          ...box(s),
          figures: [...s.querySelectorAll("figure")].map((f) => {
            const svg = f.querySelector("svg");
            let graphics = null;
            if (svg) {
              // The drawn content's extent, not just the element's box.
              const b = svg.getBBox();
              graphics = { width: b.width, height: b.height };
            }
            return {
              key: f.dataset.figure,
              ...box(f),
              svg: svg ? box(svg) : null,
              graphics,
              paths: svg ? svg.querySelectorAll("path").length : 0,
              texts: svg ? svg.querySelectorAll("text").length : 0,
            };
          }),
          tables: s.querySelectorAll("table").length,
        })),
        toc: [...document.querySelectorAll("nav.toc a")].map((a) => a.getAttribute("href")),
      };
    });
    await page.screenshot({ path: screenshot, fullPage: true });
    await page.emulateMedia({ media: "print" });
    const print = await page.evaluate(() =>
      [...document.querySelectorAll("section")].map((s) => ({
        id: s.id,
        breakBefore: getComputedStyle(s).breakBefore,
      }))
    );
    const pdf = await page.pdf({ format: "A4" });
    process.stdout.write(
      JSON.stringify({ url, requests, failed, console: console_, layout, print,
                       pdf_bytes: pdf.length, pdf_pages: (pdf.toString("latin1").match(/\/Type\s*\/Page[^s]/g) || []).length })
    );
  } finally {
    await browser.close();
  }
}

main().catch((e) => {
  process.stderr.write(String(e && e.stack ? e.stack : e) + "\n");
  process.exit(1);
});
