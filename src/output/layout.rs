//! A viewer layout for each recording (`NAME.layout.json` beside `NAME.mcap`): a Lichtblick /
//! Foxglove layout file made for the scene, so the recording opens on a useful first view.
//!
//! The file follows the layout format those viewers export and import (Lichtblick 1.28,
//! `LayoutData`: `configById`, `globalVariables`, `userNodes`, `playbackConfig`, and `layout`,
//! a tree of splits `{first, second, direction, splitPercentage}` whose leaves are panel ids
//! `TYPE!NAME`):
//!
//! - a 3D panel in frame `sim`, an orthographic top-down camera fitted to the domain
//!   (`cameraState.perspective = false`: the view is `distance` metres high, centred on
//!   `targetOffset`), no ground grid, the frame's axes hidden, and `/scene/domain`,
//!   `/scene/particles` and `/fluid/grid` on, the grid coloured by its first field with turbo
//!   over the range the run recorded (0 to the peak for a magnitude, ± the largest value for
//!   a signed field);
//! - Plot panels for what the scene has: a moving disk's velocity and position and its
//!   hydrodynamic force, IBM iterations and residual, the fluid's mass drift;
//! - the Log (`/log`) and a Raw Messages panel (`/solver/stats`).
//!
//! Plots read the MCAP log time (`receiveTime`), which is the simulated time (see the README
//! on the 1970 clock). Panel titles are set for both viewers (`lichtblickPanelTitle`,
//! `foxglovePanelTitle`).

use serde_json::{Value, json};

use crate::output::recorder::topic;
use crate::output::scene::FRAME;
use crate::scenario::{FieldKind, ParticleFields, Validated};

/// What a layout is made from, known when the recording starts.
#[derive(Clone, Debug, PartialEq)]
pub struct LayoutScene {
    /// Domain width and height [m].
    pub size: [f64; 2],
    /// The recorded fields, in `/fluid/grid` order.
    pub fields: Vec<FieldKind>,
    /// `/scene/domain` and `/scene/particles` (if any disk moves) recorded.
    pub scene: bool,
    /// `/particles` recorded.
    pub particles: bool,
    /// `/solver/stats` recorded.
    pub stats: bool,
    /// The id of the first moving disk recorded, if any.
    pub moving: Option<u32>,
    /// The per-disk fields `/particles` holds.
    pub disk_fields: ParticleFields,
    /// Disks coupled by IBM (iterations and residual recorded).
    pub ibm: bool,
}

impl LayoutScene {
    /// The scene `v` as its recording shows it.
    pub fn of(v: &Validated) -> Self {
        let p = v.particles.as_ref();
        LayoutScene {
            size: [v.file.domain.width, v.file.domain.height],
            fields: v.output.fields.clone(),
            scene: v.output.scene,
            particles: v.output.particles && p.is_some(),
            stats: v.output.stats,
            moving: p
                .and_then(|p| {
                    let ids = v.output.particle_ids.as_deref();
                    let recorded =
                        |i: usize| ids.is_none_or(|ids| ids.binary_search(&(i as u32)).is_ok());
                    (0..p.disks.len()).find(|&i| !p.disks[i].fixed && recorded(i))
                })
                .map(|i| i as u32),
            disk_fields: v.output.particle_fields,
            ibm: p.is_some_and(|p| p.coupling.ibm().is_some()),
        }
    }
}

/// The range a field's colour map spans, from the smallest and largest value recorded
/// (`None`: nothing recorded): `[0, peak]` for a magnitude (speed, solid fraction),
/// `[−m, m]` with `m` the largest magnitude for a signed field, the recorded range otherwise.
pub fn colour_range(field: FieldKind, recorded: Option<[f32; 2]>) -> Option<[f64; 2]> {
    let [lo, hi] = recorded.map(|[a, b]| [f64::from(a), f64::from(b)])?;
    if !(lo.is_finite() && hi.is_finite()) || hi < lo {
        return None;
    }
    let r = match field {
        FieldKind::Speed => [0.0, hi],
        FieldKind::SolidFraction => [0.0, 1.0],
        FieldKind::Ux | FieldKind::Uy | FieldKind::Vorticity | FieldKind::Pressure => {
            let m = lo.abs().max(hi.abs());
            [-m, m]
        }
        FieldKind::Density => [lo, hi],
    };
    // A flat field still needs a span for the colour map.
    Some(if r[1] > r[0] { r } else { [r[0] - 0.5, r[0] + 0.5] })
}

fn titled(title: &str, mut config: Value) -> Value {
    config["lichtblickPanelTitle"] = json!(title);
    config["foxglovePanelTitle"] = json!(title);
    config
}

fn plot(title: &str, paths: &[(&str, String)], unit: &str) -> Value {
    let colours = ["#4e98e2", "#f5774d", "#61cbff", "#a395e2"];
    let paths: Vec<Value> = paths
        .iter()
        .zip(colours.iter().cycle())
        .map(|((label, value), colour)| {
            json!({"value": value, "enabled": true, "timestampMethod": "receiveTime",
                   "label": label, "color": colour})
        })
        .collect();
    titled(
        title,
        json!({"paths": paths, "xAxisVal": "timestamp", "showLegend": true,
               "legendDisplay": "floating", "isSynced": true, "showXAxisLabels": true,
               "showYAxisLabels": true, "xAxisLabel": "simulated time [s]", "yAxisLabel": unit}),
    )
}

/// Splits `ids` into a column of equal panels (a tree of `column` splits).
fn column(ids: &[String]) -> Value {
    match ids {
        [] => Value::Null,
        [one] => json!(one),
        [first, rest @ ..] => json!({
            "first": first,
            "second": column(rest),
            "direction": "column",
            "splitPercentage": 100.0 / ids.len() as f64,
        }),
    }
}

/// The layout of a recording of `scene` whose grids' first field spanned `first_field`
/// (smallest, largest value; `None` if no grid was recorded).
pub fn layout(scene: &LayoutScene, first_field: Option<[f32; 2]>) -> Value {
    let [w, h] = scene.size;
    let mut topics = serde_json::Map::new();
    if scene.scene {
        topics.insert(topic::SCENE_DOMAIN.into(), json!({"visible": true}));
        if scene.moving.is_some() {
            topics.insert(topic::SCENE_PARTICLES.into(), json!({"visible": true}));
        }
    }
    if let Some(&f) = scene.fields.first() {
        let mut grid = json!({"visible": true, "colorField": f.name(), "colorMode": "colormap",
                              "colorMap": "turbo", "explicitAlpha": 1});
        if let Some([lo, hi]) = colour_range(f, first_field) {
            grid["minValue"] = json!(lo);
            grid["maxValue"] = json!(hi);
        }
        topics.insert(topic::FLUID_GRID.into(), grid);
    }
    let three_d = titled(
        "Scene",
        json!({
            "cameraState": {
                "perspective": false,
                // The orthographic view is `distance` high: the domain with a margin, whether
                // it is tall or wide (a panel about 1.5 × wider than high).
                "distance": 1.1 * h.max(w / 1.5),
                "target": [0, 0, 0],
                "targetOffset": [0.5 * w, 0.5 * h, 0],
                "targetOrientation": [0, 0, 0, 1],
                "thetaOffset": 0,
                "phi": 0,
                "fovy": 45,
                "near": 1e-4,
                "far": 100,
            },
            "followMode": "follow-none",
            "followTf": FRAME,
            "scene": {"transforms": {"showLabel": false, "axisScale": 0.05 * w.min(h)}},
            "transforms": {format!("frame:{FRAME}"): {"visible": false}},
            "topics": topics,
            "layers": {},
        }),
    );
    let mut config = serde_json::Map::new();
    config.insert("3D!scene".into(), three_d);
    let mut plots = Vec::new();
    let mut add = |id: &str, v: Value, plots: &mut Vec<String>| {
        config.insert(id.into(), v);
        plots.push(id.to_string());
    };
    if let (Some(k), true) = (scene.moving, scene.particles) {
        let disk = |field: &str| format!("{}.particles[:]{{id=={k}}}.{field}", topic::PARTICLES);
        let f = scene.disk_fields;
        if f.velocity {
            add(
                "Plot!velocity",
                plot(
                    &format!("Disk {k}: velocity [m/s]"),
                    &[("vx", disk("velocity.x")), ("vy", disk("velocity.y"))],
                    "m/s",
                ),
                &mut plots,
            );
        }
        if f.position {
            add(
                "Plot!position",
                plot(
                    &format!("Disk {k}: position [m]"),
                    &[("x", disk("position.x")), ("y", disk("position.y"))],
                    "m",
                ),
                &mut plots,
            );
        }
        if f.hydro_force {
            add(
                "Plot!force",
                plot(
                    &format!("Disk {k}: hydrodynamic force [N/m]"),
                    &[("Fx", disk("hydro_force.x")), ("Fy", disk("hydro_force.y"))],
                    "N/m",
                ),
                &mut plots,
            );
        }
    }
    if scene.stats {
        let stat = |f: &str| format!("{}.{f}", topic::SOLVER_STATS);
        if scene.ibm {
            add(
                "Plot!ibm",
                plot(
                    "IBM iterations per step",
                    &[("mean", stat("ibm_iterations")), ("max", stat("ibm_iterations_max"))],
                    "iterations",
                ),
                &mut plots,
            );
            add(
                "Plot!residual",
                plot("IBM residual", &[("residual", stat("ibm_residual"))], "relative"),
                &mut plots,
            );
        }
        if scene.moving.is_none() {
            add(
                "Plot!speed",
                plot("Peak fluid speed [m/s]", &[("max |u|", stat("max_velocity"))], "m/s"),
                &mut plots,
            );
        }
        add(
            "Plot!mass",
            plot("Fluid mass drift", &[("drift", stat("mass_drift"))], "relative"),
            &mut plots,
        );
    }
    config.insert(
        "RosOut!log".into(),
        titled("Log", json!({"searchTerms": [], "minLogLevel": 1, "topicToRender": topic::LOG})),
    );
    let mut side = vec!["RosOut!log".to_string()];
    if scene.stats {
        config.insert(
            "RawMessages!stats".into(),
            titled(
                "Solver statistics",
                json!({"topicPath": topic::SOLVER_STATS, "diffEnabled": false,
                       "diffMethod": "custom", "diffTopicPath": "",
                       "showFullMessageForDiff": false}),
            ),
        );
        side.push("RawMessages!stats".into());
    }
    // The scene on the left; the plots beside it; the log and statistics below the scene.
    let left = json!({"first": "3D!scene", "second": column(&side), "direction": "column",
                      "splitPercentage": 70});
    let tree = if plots.is_empty() {
        left
    } else {
        json!({"first": left, "second": column(&plots), "direction": "row",
               "splitPercentage": 60})
    };
    json!({
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": tree,
        "version": 1,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(moving: bool, ibm: bool) -> LayoutScene {
        LayoutScene {
            size: [0.02, 0.06],
            fields: vec![FieldKind::Speed, FieldKind::Vorticity],
            scene: true,
            particles: true,
            stats: true,
            moving: moving.then_some(0),
            disk_fields: ParticleFields::ALL,
            ibm,
        }
    }

    /// The panel ids a layout tree names.
    fn leaves(v: &Value, out: &mut Vec<String>) {
        match v {
            Value::String(s) => out.push(s.clone()),
            Value::Object(o) => {
                assert!(matches!(o["direction"].as_str(), Some("row" | "column")), "{v}");
                let p = o["splitPercentage"].as_f64().expect("splitPercentage");
                assert!(p > 0.0 && p < 100.0);
                leaves(&o["first"], out);
                leaves(&o["second"], out);
            }
            other => panic!("a tree node is a panel id or a split, not {other}"),
        }
    }

    #[test]
    fn the_layout_passes_the_viewer_import_checks_and_names_each_panel_once() {
        for (moving, ibm) in [(true, true), (true, false), (false, false)] {
            let l = layout(&scene(moving, ibm), Some([0.0, 0.058]));
            // What Lichtblick's import (`validateLayoutData`, 1.28.1) requires.
            assert!(l["configById"].is_object() && l["globalVariables"].is_object());
            assert!(l["playbackConfig"]["speed"].is_number());
            assert!(l["userNodes"].is_object());
            assert!(l["version"].as_f64().is_some_and(|v| v <= 1.0), "version 1 at most");
            let mut ids = Vec::new();
            leaves(&l["layout"], &mut ids);
            let mut configured: Vec<String> =
                l["configById"].as_object().expect("configs").keys().cloned().collect();
            configured.sort();
            let mut sorted = ids.clone();
            sorted.sort();
            assert_eq!(sorted, configured, "every panel in the tree once, each with its config");
            for id in &ids {
                let kind = id.split('!').next().expect("type");
                assert!(["3D", "Plot", "RosOut", "RawMessages"].contains(&kind), "{id}");
            }
            let plots = ids.iter().filter(|i| i.starts_with("Plot!")).count();
            assert_eq!(
                plots,
                match (moving, ibm) {
                    (true, true) => 6,
                    (true, false) => 4,
                    _ => 2,
                }
            );
        }
    }

    #[test]
    fn the_camera_fits_the_domain_and_the_colours_span_what_was_recorded() {
        let l = layout(&scene(true, false), Some([0.0, 0.058]));
        let c = &l["configById"]["3D!scene"]["cameraState"];
        assert_eq!(c["perspective"], false);
        let d = c["distance"].as_f64().expect("distance");
        assert!(d >= 0.06 && d < 0.08, "the 6 cm height with a margin: {d}");
        assert_eq!(c["targetOffset"], json!([0.01, 0.03, 0]));
        let grid = &l["configById"]["3D!scene"]["topics"]["/fluid/grid"];
        assert_eq!(grid["colorField"], "speed");
        assert_eq!(grid["visible"], true);
        assert!((grid["maxValue"].as_f64().expect("max") - 0.058).abs() < 1e-6);
        assert_eq!(grid["minValue"], 0.0);
        assert_eq!(
            colour_range(FieldKind::Ux, Some([-0.2, 0.1])),
            Some([-0.2f32 as f64, 0.2f32 as f64])
        );
        assert_eq!(colour_range(FieldKind::Speed, None), None);
        assert_eq!(colour_range(FieldKind::Speed, Some([0.0, 0.0])), Some([-0.5, 0.5]));
        assert_eq!(colour_range(FieldKind::Speed, Some([f32::NAN, 1.0])), None);
    }
}
