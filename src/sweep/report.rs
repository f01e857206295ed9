//! The sweep's files: `sweep.csv`, `sweep.json`, `tradeoff.svg` (error against wall time,
//! log–log, one series per method, the Pareto front joined) and `sweep.md` (the table, the plot
//! and the recommendations, for the docs).

use std::fmt::Write as _;
use std::path::Path;

use super::{PointResult, SweepError, SweepReport};

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SweepError + '_ {
    move |source| SweepError::Io { path: path.display().to_string(), source }
}

/// Writes the four files into `dir` (created if missing).
pub fn write_all(report: &SweepReport, dir: &Path) -> Result<(), SweepError> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let put = |name: &str, text: String| {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(io(&p))
    };
    put("sweep.csv", write_csv(report))?;
    let json =
        serde_json::to_string_pretty(report).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"));
    put("sweep.json", json + "\n")?;
    put("tradeoff.svg", write_svg(report))?;
    put("sweep.md", write_markdown(report, "tradeoff.svg"))?;
    Ok(())
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.into() }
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
            p.status.clone(),
            p.nx.to_string(),
            p.ny.to_string(),
            format!("{}", p.tau),
            format!("{:e}", p.dt),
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

fn esc(s: &str) -> String {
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
    let mut svg = String::new();
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(svg, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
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
            p.status.clone()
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
    let _ = writeln!(md, "| {} |", head.join(" | "));
    let _ = writeln!(md, "|{}", "---|".repeat(head.len()));
    for p in &r.points {
        let mut row = vec![p.index.to_string()];
        row.extend(p.settings.iter().map(|(_, v)| v.clone()));
        row.push(if p.nx > 0 {
            format!("{}×{}, τ {}", p.nx, p.ny, sig(p.tau))
        } else {
            String::new()
        });
        row.push(p.status.clone());
        row.push(format!("{:.2}", p.wall_time));
        row.push(format!("{:.0}", p.mlups));
        row.push(format!("{:.1}", p.memory_bytes as f64 / 1048576.0));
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
        let _ = writeln!(md, "| {} |", row.join(" | "));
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
    let _ = writeln!(md, "\n![error against wall time]({svg})\n");
    let _ = writeln!(md, "Cheapest setting (least wall time) within each error:\n");
    for line in r.recommendation_lines() {
        let _ = writeln!(md, "- {line}");
    }
    let _ = writeln!(md, "\nWall times on {} solver threads.", r.threads);
    md
}
