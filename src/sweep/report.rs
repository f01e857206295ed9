//! The sweep's files: `sweep.csv`, `sweep.json`, `tradeoff.svg` (error against wall time,
//! log–log, one series per method, the Pareto front joined) and `sweep.md` (the table, the plot
//! and the recommendations, for the docs).

use std::fmt::Write as _;
use std::path::Path;

use super::{PointResult, PointStatus, SweepError, SweepReport};

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SweepError + '_ {
    move |source| SweepError::Io { path: path.display().to_string(), source }
}

/// Writes the four files into `dir` (created if missing).
pub fn write_all(report: &SweepReport, dir: &Path) -> Result<(), SweepError> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let json =
        serde_json::to_string_pretty(report).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"));
    let p = dir.join("sweep.json");
    std::fs::write(&p, json + "\n").map_err(io(&p))?;
    write_views(report, dir)
}

/// Writes `sweep.csv`, `tradeoff.svg` and `sweep.md` into `dir` (its `sweep.json` untouched).
pub fn write_views(report: &SweepReport, dir: &Path) -> Result<(), SweepError> {
    let put = |name: &str, text: String| {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(io(&p))
    };
    put("sweep.csv", write_csv(report))?;
    put("tradeoff.svg", write_svg(report))?;
    put("sweep.md", write_markdown(report, "tradeoff.svg"))
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.into()
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x:.6e}"))
}

/// One row per run: the settings, status, lattice, cost, quantities and error.
pub fn write_csv(r: &SweepReport) -> String {
    let mut out = String::new();
    let qnames: Vec<String> = r
        .points
        .iter()
        .find(|p| !p.quantities.is_empty())
        .map(|p| p.quantities.iter().map(|q| format!("{} [{}]", q.name, q.unit)).collect())
        .unwrap_or_default();
    let mut head: Vec<String> = vec!["run".into()];
    head.extend(r.axes.iter().map(|a| a.key.clone()));
    head.extend(
        [
            "status",
            "nx",
            "ny",
            "tau",
            "dt [s]",
            "mach",
            "cell_reynolds",
            "steps",
            "wall_time [s]",
            "mlups",
            "memory [bytes]",
            "ibm_iterations_mean",
        ]
        .map(String::from),
    );
    head.extend(qnames.iter().cloned());
    head.extend(["error", "pareto", "reason"].map(String::from));
    out.push_str(&head.iter().map(|h| csv_field(h)).collect::<Vec<_>>().join(","));
    out.push('\n');
    for p in &r.points {
        let mut row: Vec<String> = vec![p.index.to_string()];
        row.extend(p.settings.iter().map(|(_, v)| csv_field(v)));
        row.extend([
            p.status.to_string(),
            p.nx.to_string(),
            p.ny.to_string(),
            format!("{}", p.tau),
            format!("{:e}", p.dt),
            format!("{:.4}", p.mach),
            format!("{:.2}", p.cell_reynolds),
            p.steps.to_string(),
            format!("{:.4}", p.wall_time),
            format!("{:.1}", p.mlups),
            p.memory_bytes.to_string(),
            p.ibm_iterations_mean.map_or(String::new(), |x| format!("{x:.2}")),
        ]);
        for k in 0..qnames.len() {
            row.push(opt(p.quantities.get(k).and_then(|q| q.value)));
        }
        row.push(opt(p.error));
        row.push(p.pareto.to_string());
        row.push(csv_field(p.reason.as_deref().unwrap_or("")));
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

const COLOURS: [&str; 6] = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"];

/// An SVG document's opening on a white page of `w × h` px.
fn svg_open(w: f64, h: f64, font_size: u32) -> String {
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" \
         font-family=\"sans-serif\" font-size=\"{font_size}\">\n<rect width=\"{w}\" height=\"{h}\" fill=\"white\"/>\n"
    )
}

/// Text safe in SVG (XML 1.0): markup escaped, control characters dropped.
fn esc(s: &str) -> String {
    let s: String = s.chars().filter(|c| !c.is_control() || *c == '\n' || *c == '\t').collect();
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn decade_label(k: i32) -> String {
    match k {
        -2..=3 => format!("{}", 10f64.powi(k)),
        _ => format!("1e{k}"),
    }
}

/// Error against wall time on log–log axes: one colour per series, the Pareto front joined by a
/// dashed line and ringed; runs without an error (failed, or the reference itself) are listed
/// under the plot instead.
pub fn write_svg(r: &SweepReport) -> String {
    let (w, h) = (760.0, 520.0);
    let (l, rt, t, b) = (80.0, 190.0, 40.0, 60.0);
    let pts: Vec<&PointResult> =
        r.points.iter().filter(|p| p.error.is_some_and(|e| e > 0.0) && p.wall_time > 0.0).collect();
    let mut svg = svg_open(w, h, 12);
    let _ = writeln!(
        svg,
        r#"<text x="{}" y="22" text-anchor="middle" font-size="14">{}: error against wall time ({} reference)</text>"#,
        l + (w - l - rt) / 2.0,
        esc(&r.scenario),
        esc(&r.reference)
    );
    let lg = |v: f64| v.log10();
    let span = |vals: &mut dyn Iterator<Item = f64>| {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in vals {
            lo = lo.min(lg(v));
            hi = hi.max(lg(v));
        }
        if !lo.is_finite() {
            return (0, 1);
        }
        let (a, mut z) = (lo.floor() as i32, hi.ceil() as i32);
        if z <= a {
            z = a + 1;
        }
        (a, z)
    };
    let (x0, x1) = span(&mut pts.iter().map(|p| p.wall_time));
    let (y0, y1) = span(&mut pts.iter().map(|p| p.error.unwrap_or(1.0)));
    let (pw, ph) = (w - l - rt, h - t - b);
    let sx = |v: f64| l + (lg(v) - x0 as f64) / (x1 - x0) as f64 * pw;
    let sy = |v: f64| t + ph - (lg(v) - y0 as f64) / (y1 - y0) as f64 * ph;
    let _ = writeln!(
        svg,
        r##"<rect x="{l}" y="{t}" width="{pw}" height="{ph}" fill="none" stroke="#333"/>"##
    );
    for k in x0..=x1 {
        let x = sx(10f64.powi(k));
        let _ =
            writeln!(svg, r##"<line x1="{x}" y1="{t}" x2="{x}" y2="{}" stroke="#ddd"/>"##, t + ph);
        let _ = writeln!(
            svg,
            r#"<text x="{x}" y="{}" text-anchor="middle">{}</text>"#,
            t + ph + 18.0,
            decade_label(k)
        );
    }
    for k in y0..=y1 {
        let y = sy(10f64.powi(k));
        let _ =
            writeln!(svg, r##"<line x1="{l}" y1="{y}" x2="{}" y2="{y}" stroke="#ddd"/>"##, l + pw);
        let _ = writeln!(
            svg,
            r#"<text x="{}" y="{}" text-anchor="end">{}</text>"#,
            l - 6.0,
            y + 4.0,
            decade_label(k)
        );
    }
    let _ = writeln!(
        svg,
        r#"<text x="{}" y="{}" text-anchor="middle">wall time [s]</text>"#,
        l + pw / 2.0,
        h - 18.0
    );
    let _ = writeln!(
        svg,
        r#"<text transform="translate(22 {}) rotate(-90)" text-anchor="middle">relative error</text>"#,
        t + ph / 2.0
    );
    // The Pareto front, cheapest first.
    let mut front: Vec<&&PointResult> = pts.iter().filter(|p| p.pareto).collect();
    front.sort_by(|a, b| a.wall_time.total_cmp(&b.wall_time));
    if front.len() > 1 {
        let path: Vec<String> = front
            .iter()
            .map(|p| format!("{:.1},{:.1}", sx(p.wall_time), sy(p.error.unwrap_or(1.0))))
            .collect();
        let _ = writeln!(
            svg,
            r##"<polyline points="{}" fill="none" stroke="#555" stroke-dasharray="5 4"/>"##,
            path.join(" ")
        );
    }
    let mut series: Vec<&str> = Vec::new();
    for p in &r.points {
        if !series.contains(&p.series.as_str()) {
            series.push(&p.series);
        }
    }
    for p in &pts {
        let k = series.iter().position(|s| *s == p.series).unwrap_or(0);
        let (x, y) = (sx(p.wall_time), sy(p.error.unwrap_or(1.0)));
        let c = COLOURS[k % COLOURS.len()];
        let _ = writeln!(
            svg,
            r#"<circle cx="{x:.1}" cy="{y:.1}" r="4.5" fill="{c}"><title>run {}: {} ({:.3} s, {:.3} %)</title></circle>"#,
            p.index,
            esc(&p.label()),
            p.wall_time,
            100.0 * p.error.unwrap_or(0.0)
        );
        if p.pareto {
            let _ = writeln!(
                svg,
                r#"<circle cx="{x:.1}" cy="{y:.1}" r="8" fill="none" stroke="{c}" stroke-width="1.5"/>"#
            );
        }
        let _ = writeln!(
            svg,
            r##"<text x="{:.1}" y="{:.1}" font-size="10" fill="#444">{}</text>"##,
            x + 7.0,
            y - 6.0,
            p.index
        );
    }
    let lx = l + pw + 16.0;
    let _ = writeln!(
        svg,
        r#"<text x="{lx}" y="{}" font-weight="bold">{}</text>"#,
        t + 10.0,
        esc(&r.series_key)
    );
    for (k, s) in series.iter().enumerate() {
        let y = t + 30.0 + 18.0 * k as f64;
        let _ = writeln!(
            svg,
            r#"<circle cx="{}" cy="{}" r="4.5" fill="{}"/><text x="{}" y="{}">{}</text>"#,
            lx + 5.0,
            y - 4.0,
            COLOURS[k % COLOURS.len()],
            lx + 16.0,
            y,
            esc(if s.is_empty() { "(base)" } else { s })
        );
    }
    let y = t + 40.0 + 18.0 * series.len() as f64;
    let _ = writeln!(
        svg,
        r##"<circle cx="{}" cy="{}" r="8" fill="none" stroke="#555"/><text x="{}" y="{}">Pareto front</text>"##,
        lx + 5.0,
        y - 4.0,
        lx + 16.0,
        y
    );
    let missing: Vec<&PointResult> =
        r.points.iter().filter(|p| !pts.iter().any(|q| q.index == p.index)).collect();
    for (k, p) in missing.iter().enumerate().take(12) {
        let why = if Some(p.index) == r.reference_point {
            "reference".to_string()
        } else {
            p.status.to_string()
        };
        let _ = writeln!(
            svg,
            r##"<text x="{lx}" y="{}" font-size="10" fill="#444">run {}: {}</text>"##,
            y + 24.0 + 14.0 * k as f64,
            p.index,
            esc(&why)
        );
    }
    svg.push_str("</svg>\n");
    svg
}

/// τ with the digits that matter near ½ (0.50001, not 0.5).
fn fmt_tau(t: f64) -> String {
    let s = format!("{t:.6}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// Text safe in a Markdown table cell.
fn md_cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

fn sig(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if (1e-3..1e5).contains(&v.abs()) {
        format!("{}", (v * 1e4).round() / 1e4).chars().take(8).collect()
    } else {
        format!("{v:.3e}")
    }
}

/// The table, the plot and the recommendations, as a Markdown section.
pub fn write_markdown(r: &SweepReport, svg: &str) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "## {}\n", r.scenario);
    let _ = writeln!(md, "```sh\n{}\n```\n", r.command);
    let _ = writeln!(md, "Reference ({}): {}.\n", r.reference, r.reference_description);
    if let Some(n) = &r.reference_note {
        let _ = writeln!(md, "Note: {n}.\n");
    }
    let qn: Vec<String> = r
        .points
        .iter()
        .find(|p| !p.quantities.is_empty())
        .map(|p| p.quantities.iter().map(|q| format!("{} [{}]", q.name, q.unit)).collect())
        .unwrap_or_default();
    let mut head = vec!["run".to_string()];
    head.extend(r.axes.iter().map(|a| format!("`{}`", a.key)));
    head.extend(
        ["lattice", "status", "wall [s]", "MLUPS", "memory [MiB]", "IBM sweeps"].map(String::from),
    );
    head.extend(qn.iter().cloned());
    head.extend(["error", "Pareto"].map(String::from));
    let _ = writeln!(md, "| {} |", head.iter().map(|c| md_cell(c)).collect::<Vec<_>>().join(" | "));
    let _ = writeln!(md, "|{}", "---|".repeat(head.len()));
    for p in &r.points {
        let mut row = vec![p.index.to_string()];
        row.extend(p.settings.iter().map(|(_, v)| v.clone()));
        row.push(if p.nx > 0 {
            format!("{}×{}, τ {}, Ma {:.3}", p.nx, p.ny, fmt_tau(p.tau), p.mach)
        } else {
            String::new()
        });
        row.push(p.status.to_string());
        if p.steps > 0 {
            row.push(format!("{:.2}", p.wall_time));
            row.push(format!("{:.0}", p.mlups));
            row.push(format!("{:.1}", p.memory_bytes as f64 / 1048576.0));
        } else {
            row.extend(["–", "–", "–"].map(String::from));
        }
        row.push(p.ibm_iterations_mean.map_or("–".into(), |x| format!("{x:.1}")));
        for k in 0..qn.len() {
            row.push(p.quantities.get(k).and_then(|q| q.value).map_or("–".into(), sig));
        }
        row.push(match p.error {
            _ if Some(p.index) == r.reference_point => "reference".into(),
            Some(e) => format!("{:.2} %", 100.0 * e),
            None => "–".into(),
        });
        row.push(if p.pareto { "●".into() } else { String::new() });
        let _ =
            writeln!(md, "| {} |", row.iter().map(|c| md_cell(c)).collect::<Vec<_>>().join(" | "));
    }
    if let Some(p) = r.points.iter().find(|p| p.quantities.iter().any(|q| q.expected.is_some())) {
        let ex: Vec<String> = p
            .quantities
            .iter()
            .filter_map(|q| q.expected.map(|e| format!("{} = {} {}", q.name, sig(e), q.unit)))
            .collect();
        let _ = writeln!(md, "\nExpected (first run's scene): {}.", ex.join(", "));
    }
    let failed: Vec<&PointResult> = r.points.iter().filter(|p| p.reason.is_some()).collect();
    if !failed.is_empty() {
        let _ = writeln!(md, "\nRuns that did not complete:\n");
        for p in failed {
            let _ = writeln!(
                md,
                "- run {} ({}): {}",
                p.index,
                p.status,
                p.reason.as_deref().unwrap_or("")
            );
        }
    }
    let series = convergence(r);
    if series.iter().any(|c| c.order.is_some()) {
        let _ = writeln!(
            md,
            "\nObserved order of convergence: the slope of ln error against ln h over the runs \
             that differ only in `{SPACING_KEY}` (least squares), and between the two finest.\n"
        );
        let _ = writeln!(
            md,
            "| series | h [m]: error | order | order, two finest |\n|---|---|---|---|"
        );
        for c in series.iter().filter(|c| c.order.is_some()) {
            let errs: Vec<String> =
                c.points.iter().map(|(h, e)| format!("{h}: {:.2} %", 100.0 * e)).collect();
            let o = |x: Option<f64>| x.map_or("–".into(), |x| format!("{x:.2}"));
            let label = if c.label.is_empty() { "all" } else { c.label.as_str() };
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} |",
                md_cell(label),
                errs.join(", "),
                o(c.order),
                o(c.finest_order)
            );
        }
    }
    let _ = writeln!(md, "\n![error against wall time]({svg})\n");
    let _ = writeln!(md, "Cheapest setting (least wall time) within each error:\n");
    for line in r.recommendation_lines() {
        let _ = writeln!(md, "- {line}");
    }
    let _ = writeln!(md, "\nWall times on {} solver threads.", r.threads);
    md
}

/// The scenario key a resolution study varies.
pub const SPACING_KEY: &str = "domain.spacing";

/// One series of a resolution study: the runs of a sweep that differ only in
/// [`SPACING_KEY`].
#[derive(Clone, Debug, PartialEq)]
pub struct ConvergenceSeries {
    /// The other varied settings, `key=value` joined by spaces (empty if spacing is the only
    /// axis).
    pub label: String,
    /// Lattice spacing [m] and relative error of its completed runs that have an error,
    /// coarsest first.
    pub points: Vec<(f64, f64)>,
    /// The observed order: the least-squares slope of `ln error` against `ln h`, with two or
    /// more points of positive error.
    pub order: Option<f64>,
    /// The order between the two finest of them, `ln(e₁/e₂)/ln(h₁/h₂)`.
    pub finest_order: Option<f64>,
}

/// The sweep's runs grouped into resolution series, in the order their first runs appear;
/// empty unless the sweep varies [`SPACING_KEY`].
pub fn convergence(r: &SweepReport) -> Vec<ConvergenceSeries> {
    if !r.axes.iter().any(|a| a.key == SPACING_KEY) {
        return Vec::new();
    }
    let mut out: Vec<ConvergenceSeries> = Vec::new();
    for p in &r.points {
        let label: Vec<String> = p
            .settings
            .iter()
            .filter(|(k, _)| k != SPACING_KEY)
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        let label = label.join(" ");
        let h = p.settings.iter().find(|(k, _)| k == SPACING_KEY).and_then(|(_, v)| v.parse().ok());
        let at = match out.iter().position(|c| c.label == label) {
            Some(i) => i,
            None => {
                out.push(ConvergenceSeries {
                    label,
                    points: Vec::new(),
                    order: None,
                    finest_order: None,
                });
                out.len() - 1
            }
        };
        if let (Some(h), Some(e), PointStatus::Completed) = (h, p.error, p.status)
            && h > 0.0
            && e > 0.0
            && e.is_finite()
        {
            out[at].points.push((h, e));
        }
    }
    for c in &mut out {
        c.points.sort_by(|a, b| b.0.total_cmp(&a.0));
        let logs: Vec<(f64, f64)> = c.points.iter().map(|&(h, e)| (h.ln(), e.ln())).collect();
        let n = logs.len() as f64;
        if logs.len() >= 2 {
            let (mx, my) = (
                logs.iter().map(|p| p.0).sum::<f64>() / n,
                logs.iter().map(|p| p.1).sum::<f64>() / n,
            );
            let sxx: f64 = logs.iter().map(|p| (p.0 - mx).powi(2)).sum();
            let sxy: f64 = logs.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
            c.order = (sxx > 0.0).then(|| sxy / sxx);
        }
        if let [.., (h1, e1), (h2, e2)] = logs[..] {
            c.finest_order = (h1 != h2).then(|| (e1 - e2) / (h1 - h2));
        }
    }
    out
}

/// The quantity that stopped a run, from its reason (`diverged at step N: mach at cell …`).
fn cause(p: &PointResult) -> String {
    let r = p.reason.as_deref().unwrap_or("");
    if r.contains("ran away") {
        return "runaway".into();
    }
    let after = r.split_once(": ").map_or(r, |(_, b)| b);
    after.split_whitespace().next().unwrap_or("").trim_end_matches(':').to_string()
}

/// A stability map: for each series value (a panel), the outcome of every (x, y) pair of the
/// keys `x_key`, `y_key`: "stable" (completed, bounded) or the step at which the monitor stopped
/// the run. Columns and rows are labelled with the derived τ and Mach of their first run.
/// Returns `(markdown, svg)`.
pub fn write_map(
    r: &SweepReport,
    x_key: &str,
    y_key: &str,
) -> Result<(String, String), SweepError> {
    let axis = |k: &str| {
        r.axes.iter().find(|a| a.key == k).cloned().ok_or_else(|| SweepError::Axis {
            spec: k.into(),
            why: "--map names a key that is not varied".into(),
        })
    };
    let (ax, ay) = (axis(x_key)?, axis(y_key)?);
    // One panel per series value, unless the series is one of the map's own axes.
    let split = r.series_key != x_key && r.series_key != y_key;
    let mut panels: Vec<&str> = Vec::new();
    for p in &r.points {
        let name = if split { p.series.as_str() } else { "" };
        if !panels.contains(&name) {
            panels.push(name);
        }
    }
    let has = |p: &PointResult, key: &str, val: &str| {
        p.settings.iter().any(|(k, v)| k == key && v == val)
    };
    let find = |panel: &str, xv: &str, yv: &str| {
        r.points
            .iter()
            .find(|p| (!split || p.series == panel) && has(p, x_key, xv) && has(p, y_key, yv))
    };
    let outcome = |p: Option<&PointResult>| match p {
        None => ("", "#ffffff"),
        Some(p) if p.status == "completed" => ("stable", "#b7e4b0"),
        Some(p) if p.status == "invalid" => ("refused", "#dddddd"),
        Some(p) if p.status == "skipped" => ("same", "#ffffff"),
        Some(p) if p.status == "diverged" => ("diverged", "#f4a6a6"),
        Some(p) if p.status == "stopped" => ("stopped", "#eeeeaa"),
        Some(_) => ("failed", "#f4a6a6"),
    };
    // A column (row) is labelled with τ (Mach) when all its runs share it; otherwise each cell
    // says its own.
    let shared = |key: &str, val: &str, f: &dyn Fn(&PointResult) -> f64| {
        let vals: Vec<f64> =
            r.points.iter().filter(|p| p.nx > 0 && has(p, key, val)).map(f).collect();
        let first = *vals.first()?;
        vals.iter().all(|v| (v - first).abs() <= 1e-3 * first.abs()).then_some(first)
    };
    let col_label = |xv: &str| match shared(x_key, xv, &|p| p.tau) {
        Some(t) => format!("τ {}", fmt_tau(t)),
        None => xv.to_string(),
    };
    let row_label = |yv: &str| match shared(y_key, yv, &|p| p.mach) {
        Some(m) => format!("Ma {m:.3}"),
        None => yv.to_string(),
    };
    let cell_note = |p: &PointResult, xv: &str, yv: &str| {
        let mut n = Vec::new();
        if shared(x_key, xv, &|p| p.tau).is_none() {
            n.push(format!("τ {}", fmt_tau(p.tau)));
        }
        if shared(y_key, yv, &|p| p.mach).is_none() {
            n.push(format!("Ma {:.3}", p.mach));
        }
        n.join(", ")
    };
    let mut md = String::new();
    let _ = writeln!(md, "## Stability map: {}\n", r.scenario);
    let _ = writeln!(md, "```sh\n{}\n```\n", r.command);
    let _ = writeln!(
        md,
        "Columns `{x_key}`, rows `{y_key}`, labelled with the derived τ and the Mach number of \
         the expected peak speed. \"stable\": every step ran and the monitor's checks passed; \
         \"diverged at N (quantity)\": stopped by the fluid monitor at step N; \"failed at N \
         (runaway, overlap)\": stopped by the particle checks; \"refused\": rejected at \
         validation. Where a column's runs differ in τ, or a row's in Mach, each cell says its \
         own.\n"
    );
    for panel in &panels {
        if split {
            let name = if panel.is_empty() { "(base)" } else { panel };
            let _ = writeln!(md, "**{} = {}**\n", r.series_key, md_cell(name));
        }
        let mut head = vec![format!("{y_key} \\ {x_key}")];
        let label = |v: &str, l: String| if l == v { l } else { format!("{v} ({l})") };
        head.extend(ax.values.iter().map(|xv| label(xv, col_label(xv))));
        let _ =
            writeln!(md, "| {} |", head.iter().map(|c| md_cell(c)).collect::<Vec<_>>().join(" | "));
        let _ = writeln!(md, "|{}", "---|".repeat(head.len()));
        for yv in &ay.values {
            let mut row = vec![label(yv, row_label(yv))];
            for xv in &ax.values {
                let p = find(panel, xv, yv);
                let (word, _) = outcome(p);
                let mut text = match p {
                    Some(p) if word == "diverged" || word == "failed" => {
                        format!("{word} at {} ({})", p.steps, cause(p))
                    }
                    _ => word.to_string(),
                };
                if let Some(p) = p.filter(|p| p.nx > 0) {
                    let note = cell_note(p, xv, yv);
                    if !note.is_empty() {
                        text = format!("{text}; {note}");
                    }
                }
                row.push(text);
            }
            let _ = writeln!(
                md,
                "| {} |",
                row.iter().map(|c| md_cell(c)).collect::<Vec<_>>().join(" | ")
            );
        }
        md.push('\n');
    }
    let (cw, ch, left, top) = (74.0, 26.0, 130.0, 60.0);
    let pw = cw * ax.values.len() as f64;
    let ph = ch * ay.values.len() as f64;
    let w = left + (pw + 30.0) * panels.len() as f64 + 20.0;
    let h = top + ph + 50.0;
    let mut svg = svg_open(w, h, 11);
    let _ = writeln!(
        svg,
        r#"<text x="10" y="20" font-size="14">{}: stability (green stable, red diverged at the step shown, grey refused)</text>"#,
        esc(&r.scenario)
    );
    for (k, panel) in panels.iter().enumerate() {
        let x0 = left + k as f64 * (pw + 30.0);
        let name = if panel.is_empty() { "(base)" } else { panel };
        let _ = writeln!(
            svg,
            r#"<text x="{}" y="{}" text-anchor="middle" font-weight="bold">{}</text>"#,
            x0 + pw / 2.0,
            top - 24.0,
            esc(name)
        );
        for (i, xv) in ax.values.iter().enumerate() {
            let _ = writeln!(
                svg,
                r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
                x0 + (i as f64 + 0.5) * cw,
                top - 6.0,
                esc(&col_label(xv))
            );
        }
        for (j, yv) in ay.values.iter().enumerate() {
            let y = top + j as f64 * ch;
            if k == 0 {
                let _ = writeln!(
                    svg,
                    r#"<text x="{}" y="{}" text-anchor="end">{}</text>"#,
                    left - 8.0,
                    y + ch / 2.0 + 4.0,
                    esc(&row_label(yv))
                );
            }
            for (i, xv) in ax.values.iter().enumerate() {
                let p = find(panel, xv, yv);
                let (word, colour) = outcome(p);
                let x = x0 + i as f64 * cw;
                let title = p.map_or(String::new(), |p| {
                    format!("run {}: {} {}", p.index, p.status, p.reason.as_deref().unwrap_or(""))
                });
                let _ = writeln!(
                    svg,
                    r##"<rect x="{x}" y="{y}" width="{cw}" height="{ch}" fill="{colour}" stroke="#888"><title>{}</title></rect>"##,
                    esc(&title)
                );
                let text = match p {
                    Some(p) if word == "diverged" || word == "failed" => p.steps.to_string(),
                    _ if word == "stable" => "✓".into(),
                    _ => word.to_string(),
                };
                let _ = writeln!(
                    svg,
                    r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
                    x + cw / 2.0,
                    y + ch / 2.0 + 4.0,
                    esc(&text)
                );
            }
        }
    }
    let _ = writeln!(
        svg,
        r#"<text x="10" y="{}">columns: {}; rows: {}</text>"#,
        h - 16.0,
        esc(x_key),
        esc(y_key)
    );
    svg.push_str("</svg>\n");
    Ok((md, svg))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::AxisReport;

    /// A report of `(spacing, weighting, error)` runs, every other field left empty.
    fn report(runs: &[(&str, &str, Option<f64>)]) -> SweepReport {
        let axis = |k: &str| AxisReport { key: k.into(), values: Vec::new() };
        let base: PointResult = serde_json::from_value(serde_json::json!({
            "index": 0, "settings": [], "series": "", "status": "completed", "reason": null,
            "warnings": [], "nx": 0, "ny": 0, "tau": 0.6, "dt": 0.0, "mach": 0.0,
            "cell_reynolds": 0.0, "steps": 0, "cell_updates": 0, "wall_time": 0.0, "mlups": 0.0,
            "memory_bytes": 0, "stage_times": [], "ibm_iterations_mean": null,
            "quantities": [], "error": null, "pareto": false
        }))
        .expect("a point");
        let points = runs
            .iter()
            .enumerate()
            .map(|(i, &(h, w, e))| PointResult {
                index: i,
                settings: vec![
                    (SPACING_KEY.into(), h.into()),
                    ("coupling.weighting".into(), w.into()),
                ],
                error: e,
                ..base.clone()
            })
            .collect();
        SweepReport {
            scenario: "s".into(),
            command: String::new(),
            reference: "r".into(),
            reference_description: String::new(),
            reference_point: None,
            reference_note: None,
            axes: vec![axis(SPACING_KEY), axis("coupling.weighting")],
            series_key: String::new(),
            threads: 1,
            points,
            recommendations: Vec::new(),
        }
    }

    #[test]
    fn convergence_orders_are_the_slopes_of_each_series() {
        // Errors 0.08 h² and 0.3 h (h in units of 1e-4), one run without an error.
        let r = report(&[
            ("0.0004", "a", Some(0.08 * 16.0)),
            ("0.0004", "b", Some(0.3 * 4.0)),
            ("0.0002", "a", Some(0.08 * 4.0)),
            ("0.0002", "b", None),
            ("0.0001", "a", Some(0.08)),
            ("0.0001", "b", Some(0.3)),
        ]);
        let c = convergence(&r);
        assert_eq!(c.len(), 2);
        assert_eq!(c[0].label, "coupling.weighting=a");
        assert_eq!(c[0].points.len(), 3);
        assert!((c[0].order.expect("fit") - 2.0).abs() < 1e-12);
        assert!((c[0].finest_order.expect("pair") - 2.0).abs() < 1e-12);
        assert_eq!(c[1].points.len(), 2);
        assert!((c[1].order.expect("fit") - 1.0).abs() < 1e-12);
        let md = write_markdown(&r, "t.svg");
        assert!(md.contains("| coupling.weighting=a | 0.0004: 128.00 %, 0.0002: 32.00 %, 0.0001: 8.00 % | 2.00 | 2.00 |"), "{md}");
        // No spacing axis, no series.
        let mut flat = r.clone();
        flat.axes.remove(0);
        assert!(convergence(&flat).is_empty());
    }
}
