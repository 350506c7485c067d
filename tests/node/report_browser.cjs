// Open a forcetune HTML report in headless Chromium (playwright-core), record every request
// the page makes and every console message, time how long it takes until every chart is
// drawn, measure every section and figure, drive the charts as a person would (drag to
// zoom, Shift+drag to pan, hover to read the cursor, toggle a series, switch dB/linear),
// take a full-page screenshot, check the print view, and print what was found as JSON.
//
// usage: node report_browser.cjs NODE_DIR CHROMIUM REPORT.html SCREENSHOT.png FLAGS_JSON [PLAN_JSON]
// (FLAGS_JSON: the Chromium flags, a JSON list, from forcetune.report.pdf.CHROMIUM_FLAGS;
//  PLAN_JSON: a JSON list of actions, each {"do": "zoom"|"pan"|"read"|"toggle"|"db"|"reset",
//  "key": chart key, "panel": index, ...}; see act() below.)
"use strict";
const path = require("path");

// The state of one panel of a chart: its x range, the points drawn and the readout.
async function panelState(page, key, panel) {
  return page.evaluate(([key, panel]) => {
    const st = window.forcetune.charts[key];
    const p = st.panels[panel];
    const u = p.uplot;
    const shown = u.series.slice(1).filter((s) => s.show).map((s) => s.label);
    return {
      x: [u.scales.x.min, u.scales.x.max],
      y: [u.scales.y.min, u.scales.y.max],
      points: u.data[0].length,
      firstX: u.data[0][0],
      lastX: u.data[0][u.data[0].length - 1],
      envelope: p.envelope || null,
      readout: p.readout.textContent,
      readoutX: p.readout.dataset.x === undefined ? null : Number(p.readout.dataset.x),
      readoutIndex: p.readout.dataset.index === undefined ? null : Number(p.readout.dataset.index),
      readoutValues: p.readout.dataset.values ? JSON.parse(p.readout.dataset.values) : null,
      yLabel: u.axes[1].label,
      shown,
      db: st.db,
      maxDrawn: u.data.slice(1).map((a) => { let m = -Infinity; for (const v of a) if (v !== null && v > m) m = v; return m; }),
    };
  }, [key, panel]);
}

// Page coordinates of x value `x` (and of the plot's vertical middle) in a panel.
async function point(page, key, panel, x, yFrac) {
  await page.evaluate(([key, panel]) => {
    window.forcetune.charts[key].panels[panel].plot.scrollIntoView({ block: "center" });
  }, [key, panel]);
  return page.evaluate(([key, panel, x, yFrac]) => {
    const u = window.forcetune.charts[key].panels[panel].uplot;
    const r = u.over.getBoundingClientRect();
    return { x: r.left + u.valToPos(x, "x"), y: r.top + r.height * (yFrac === undefined ? 0.5 : yFrac) };
  }, [key, panel, x, yFrac]);
}

async function act(page, a) {
  const out = { do: a.do, key: a.key, panel: a.panel || 0 };
  const panel = a.panel || 0;
  if (a.do === "zoom" || a.do === "pan") {
    const p0 = await point(page, a.key, panel, a.x0, 0.5);
    const p1 = await point(page, a.key, panel, a.x1, 0.5);
    if (a.do === "pan") await page.keyboard.down("Shift");
    await page.mouse.move(p0.x, p0.y);
    await page.mouse.down();
    await page.mouse.move((p0.x + p1.x) / 2, p0.y, { steps: 4 });
    await page.mouse.move(p1.x, p1.y, { steps: 4 });
    await page.mouse.up();
    if (a.do === "pan") await page.keyboard.up("Shift");
    await page.waitForTimeout(150);  // the re-cut of a time window is scheduled after the zoom
  } else if (a.do === "read") {
    const p = await point(page, a.key, panel, a.x, 0.5);
    await page.mouse.move(p.x, p.y);
    await page.waitForTimeout(50);
  } else if (a.do === "toggle") {
    const box = page.locator(`#fig-${a.key} input[data-series="${a.label}"]`);
    await box.scrollIntoViewIfNeeded();
    await box.click();
  } else if (a.do === "db" || a.do === "reset") {
    const b = page.locator(`#fig-${a.key} button[data-action="${a.do}"]`);
    await b.scrollIntoViewIfNeeded();
    await b.click();
    await page.waitForTimeout(150);
  }
  Object.assign(out, await panelState(page, a.key, panel));
  if (a.do === "read") {
    // move away so the next action starts from a clean cursor
    await page.mouse.move(1, 1);
  }
  return out;
}

async function main() {
  const [nodeDir, executablePath, report, screenshot, flags, planText] = process.argv.slice(2);
  const plan = planText ? JSON.parse(planText) : [];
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
    const t0 = Date.now();
    await page.goto(url, { waitUntil: "load" });
    await page.waitForFunction(() => window.forcetune && window.forcetune.ready, null, { timeout: 60000 });
    const openMs = Date.now() - t0;
    const timing = await page.evaluate(() => {
      const n = performance.getEntriesByType("navigation")[0];
      return { readyMs: window.forcetune.readyMs, domContentLoadedMs: n.domContentLoadedEventEnd, loadMs: n.loadEventEnd };
    });
    const layout = await page.evaluate(() => {
      const box = (el) => {
        const r = el.getBoundingClientRect();
        return { width: r.width, height: r.height };
      };
      return {
        title: document.title,
        scripts: document.querySelectorAll("script:not([type])").length,
        dataBlocks: document.querySelectorAll('script[type="application/json"]').length,
        chartErrors: window.forcetune.errors,
        width: document.documentElement.scrollWidth,
        height: document.documentElement.scrollHeight,
        headline: [...document.querySelectorAll("#headline .hl")].map((h) => ({ key: h.dataset.headline, text: h.textContent, ...box(h) })),
        sections: [...document.querySelectorAll("section")].map((s) => ({
          id: s.id,
          heading: s.querySelector("h2") ? s.querySelector("h2").textContent : null,
          ...box(s),
          figures: [...s.querySelectorAll("figure")].map((f) => ({
            key: f.dataset.figure,
            ...box(f),
            live: f.classList.contains("live-ready"),
            liveBox: box(f.querySelector(".live")),
            staticShown: getComputedStyle(f.querySelector(".static")).display !== "none",
            canvases: f.querySelectorAll(".live canvas").length,
            panels: window.forcetune.charts[f.dataset.figure] ? window.forcetune.charts[f.dataset.figure].panels.length : 0,
            // every panel zoomable: uPlot's drag-to-zoom is on
            zoomable: window.forcetune.charts[f.dataset.figure]
              ? window.forcetune.charts[f.dataset.figure].panels.every((p) => p.uplot.cursor.drag.setScale && p.uplot.cursor.drag.x)
              : false,
          })),
          tables: s.querySelectorAll("table").length,
        })),
        toc: [...document.querySelectorAll("nav.toc a")].map((a) => a.getAttribute("href")),
        // the labels a log y axis gives to ticks at 1, 2 and 5 of a decade and between
        logTicks: Object.values(window.forcetune.charts).flatMap((c) => c.panels)
          .filter((p) => p.uplot.scales.y.distr === 3)
          .map((p) => p.uplot.axes[1].values(p.uplot, [1e-6, 2e-6, 3e-6, 1e-3, 10], 1, 1, 1)),
        // and a linear axis over a narrow range (coherence near 1), its spacing 1e-4
        linTicks: Object.values(window.forcetune.charts).flatMap((c) => c.panels)
          .filter((p) => p.uplot.scales.y.distr !== 3)
          .map((p) => p.uplot.axes[1].values(p.uplot, [0.9998, 0.9999, 1], 1, 1, 1e-4)),
        provenanceOpen: document.querySelector("details.provenance") ? document.querySelector("details.provenance").open : null,
      };
    });
    const actions = [];
    for (const a of plan) actions.push(await act(page, a));
    await page.evaluate(() => window.scrollTo(0, 0));
    await page.screenshot({ path: screenshot, fullPage: true });
    await page.emulateMedia({ media: "print" });
    const print = await page.evaluate(() => ({
      sections: [...document.querySelectorAll("section")].map((s) => ({
        id: s.id,
        breakBefore: getComputedStyle(s).breakBefore,
      })),
      // the collapsed provenance prints open: its tables take room on the page
      provenanceHeight: [...document.querySelectorAll("details.provenance .table-scroll")]
        .reduce((h, t) => h + t.getBoundingClientRect().height, 0),
      figures: [...document.querySelectorAll("figure.chart")].map((f) => {
        const svg = f.querySelector(".static svg");
        const b = svg.getBBox();
        return {
          key: f.dataset.figure,
          liveShown: getComputedStyle(f.querySelector(".live")).display !== "none",
          staticShown: getComputedStyle(f.querySelector(".static")).display !== "none",
          svgWidth: svg.getBoundingClientRect().width,
          graphics: { width: b.width, height: b.height },
          paths: svg.querySelectorAll("path").length,
          texts: svg.querySelectorAll("text").length,
        };
      }),
    }));
    const pdf = await page.pdf({ format: "A4" });
    process.stdout.write(
      JSON.stringify({ url, requests, failed, console: console_, openMs, timing, layout, actions, print,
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
