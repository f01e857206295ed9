//! Foxglove well-known messages (protobuf) of the recording: the disks and the domain as
//! `foxglove.SceneUpdate`, fluid fields as `foxglove.Grid`, solver warnings as `foxglove.Log`.
//! Everything lives in the `sim` frame: x to the right, y up, metres, z = 0 the fluid plane.

use foxglove::messages::{
    ArrowPrimitive, Color, CylinderPrimitive, Grid, LinePrimitive, Log, PackedElementField, Point3,
    Pose, Quaternion, SceneEntity, SceneUpdate, Timestamp, Vector2, Vector3, line_primitive, log,
    packed_element_field,
};

/// Frame id of every message.
pub const FRAME: &str = "sim";

/// A viewer timestamp `ns` nanoseconds after t = 0.
pub fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn pose(x: f64, y: f64, z: f64, angle: f64) -> Pose {
    let (s, c) = (0.5 * angle).sin_cos();
    Pose {
        position: Some(Vector3 { x, y, z }),
        orientation: Some(Quaternion { x: 0.0, y: 0.0, z: s, w: c }),
    }
}

// Colours readable on the viewers' dark and light themes and over the turbo colormap of the
// fluid grid (blue → green → yellow → red): moving disks magenta, fixed ones neutral grey,
// both inside a two-stroke outline, a dark core on a light halo, one of which stands out
// whatever is behind it; walls the same two strokes, periodic sides a dashed mid grey.
const MOVING: Color = Color { r: 0.85, g: 0.25, b: 0.85, a: 1.0 };
const FIXED: Color = Color { r: 0.62, g: 0.62, b: 0.62, a: 1.0 };
const MARK: Color = Color { r: 0.05, g: 0.05, b: 0.05, a: 1.0 };
const ARROW: Color = Color { r: 0.2, g: 0.4, b: 0.95, a: 1.0 };
const CORE: Color = Color { r: 0.0, g: 0.0, b: 0.0, a: 1.0 };
const HALO: Color = Color { r: 1.0, g: 1.0, b: 1.0, a: 1.0 };
const PERIODIC: Color = Color { r: 0.5, g: 0.5, b: 0.5, a: 1.0 };

/// Points of a circle of radius `r` about the origin at height `z` (48 of them, a loop).
fn circle(r: f64, z: f64) -> Vec<Point3> {
    (0..48)
        .map(|k| {
            let a = std::f64::consts::TAU * f64::from(k) / 48.0;
            Point3 { x: r * a.cos(), y: r * a.sin(), z }
        })
        .collect()
}

/// A two-stroke line: a light halo `2 w` wide under a dark core `w` wide.
fn outlined(
    kind: line_primitive::Type,
    pose: Pose,
    points: Vec<Point3>,
    w: f64,
) -> [LinePrimitive; 2] {
    let stroke = |thickness, color| LinePrimitive {
        r#type: kind as i32,
        pose: Some(pose),
        thickness,
        scale_invariant: false,
        points: points.clone(),
        color: Some(color),
        colors: Vec::new(),
        indices: Vec::new(),
    };
    [stroke(2.0 * w, HALO), stroke(w, CORE)]
}

/// One disk to draw.
#[derive(Clone, Copy, Debug)]
pub struct DiskView {
    /// Particle id.
    pub id: u32,
    /// Centre [m].
    pub position: [f64; 2],
    /// Radius [m].
    pub radius: f64,
    /// Angle [rad].
    pub angle: f64,
    /// Hydrodynamic force [N/m], drawn as an arrow when given.
    pub force: Option<[f64; 2]>,
}

/// The primitives of one disk: a thin cylinder, a radius line that shows its rotation, and an
/// optional force arrow of length `arrow_len` [m].
fn disk_primitives(d: &DiskView, color: Color, e: &mut SceneEntity, arrow_len: f64) {
    let [x, y] = d.position;
    let r = d.radius;
    let thick = 0.1 * r;
    e.cylinders.push(CylinderPrimitive {
        pose: Some(pose(x, y, 0.0, d.angle)),
        size: Some(Vector3 { x: 2.0 * r, y: 2.0 * r, z: thick }),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color: Some(color),
    });
    e.lines.extend(outlined(
        line_primitive::Type::LineLoop,
        pose(x, y, 0.0, d.angle),
        circle(r, thick),
        0.08 * r,
    ));
    e.lines.push(LinePrimitive {
        r#type: line_primitive::Type::LineList as i32,
        pose: Some(pose(x, y, 0.0, d.angle)),
        thickness: 0.08 * r,
        scale_invariant: false,
        points: vec![Point3 { x: 0.0, y: 0.0, z: thick }, Point3 { x: r, y: 0.0, z: thick }],
        color: Some(MARK),
        colors: Vec::new(),
        indices: Vec::new(),
    });
    if let Some([fx, fy]) = d.force
        && arrow_len > 0.0
        && (fx != 0.0 || fy != 0.0)
    {
        e.arrows.push(arrow(x, y, thick, fy.atan2(fx), r, arrow_len));
    }
}

/// Moving disks above which `/scene/particles` draws them all in one entity
/// ([`crate::scenario::SCENE_ONE_ENTITY_ABOVE`], which the recording's size estimate uses).
pub const ONE_ENTITY_ABOVE: usize = crate::scenario::SCENE_ONE_ENTITY_ABOVE;

/// `/scene/particles`: one entity `particle/<id>` per moving disk, or, above
/// [`ONE_ENTITY_ABOVE`] disks, one entity `particles` holding them all ([`compact_disks`]).
/// Force arrows, when drawn, are scaled so the largest force of the frame is two diameters
/// long.
pub fn particles_update(ns: u64, disks: &[DiskView]) -> SceneUpdate {
    let fmax = disks.iter().filter_map(|d| d.force.map(|[x, y]| x.hypot(y))).fold(0.0f64, f64::max);
    let arrow_len = |d: &DiskView| match d.force {
        Some([x, y]) if fmax > 0.0 => 4.0 * d.radius * x.hypot(y) / fmax,
        _ => 0.0,
    };
    let entity = |id: String| SceneEntity {
        timestamp: Some(timestamp(ns)),
        frame_id: FRAME.into(),
        id,
        ..Default::default()
    };
    if disks.len() > ONE_ENTITY_ABOVE {
        let mut e = entity("particles".into());
        compact_disks(disks, MOVING, &mut e, arrow_len);
        return SceneUpdate { deletions: Vec::new(), entities: vec![e] };
    }
    let entities = disks
        .iter()
        .map(|d| {
            let mut e = entity(format!("particle/{}", d.id));
            disk_primitives(d, MOVING, &mut e, arrow_len(d));
            e
        })
        .collect();
    SceneUpdate { deletions: Vec::new(), entities }
}

/// Many disks in one entity, a few dozen bytes each: the two-stroke outline as two flat
/// cylinders under the disk's own (a light halo 1.08 r, a dark core 1.04 r, the disk 0.96 r,
/// each face a little above the last, so a top view shows two rings around the fill), the
/// rotation marks together in one line list, and the force arrows: 409 bytes a disk a frame
/// (1000 disks, no arrows), where the loops of [`disk_primitives`] (48 points a stroke) take
/// 3208.
fn compact_disks(
    disks: &[DiskView],
    color: Color,
    e: &mut SceneEntity,
    arrow_len: impl Fn(&DiskView) -> f64,
) {
    let mut marks = Vec::with_capacity(2 * disks.len());
    for d in disks {
        let [x, y] = d.position;
        let r = d.radius;
        let thick = 0.1 * r;
        for (k, (scale, c)) in [(1.08, HALO), (1.04, CORE), (0.96, color)].into_iter().enumerate() {
            // Round: no need of the disk's angle (the mark shows it).
            e.cylinders.push(CylinderPrimitive {
                pose: Some(pose(x, y, 0.01 * r * k as f64, 0.0)),
                size: Some(Vector3 { x: 2.0 * scale * r, y: 2.0 * scale * r, z: thick }),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: Some(c),
            });
        }
        let (s, c) = d.angle.sin_cos();
        marks.push(Point3 { x, y, z: thick });
        marks.push(Point3 { x: x + r * c, y: y + r * s, z: thick });
        let len = arrow_len(d);
        if let Some([fx, fy]) = d.force
            && len > 0.0
        {
            e.arrows.push(arrow(x, y, thick, fy.atan2(fx), r, len));
        }
    }
    let thickness = disks.iter().map(|d| 0.08 * d.radius).fold(f64::INFINITY, f64::min);
    e.lines.push(LinePrimitive {
        r#type: line_primitive::Type::LineList as i32,
        pose: Some(pose(0.0, 0.0, 0.0, 0.0)),
        thickness,
        scale_invariant: false,
        points: marks,
        color: Some(MARK),
        colors: Vec::new(),
        indices: Vec::new(),
    });
}

/// A force arrow from `(x, y, z)` along angle `angle`, `len` long, for a disk of radius `r`.
fn arrow(x: f64, y: f64, z: f64, angle: f64, r: f64, len: f64) -> ArrowPrimitive {
    ArrowPrimitive {
        pose: Some(pose(x, y, z, angle)),
        shaft_length: 0.75 * len,
        shaft_diameter: 0.1 * r,
        head_length: 0.25 * len,
        head_diameter: 0.25 * r,
        color: Some(ARROW),
    }
}

/// Which sides of the domain are walls (`true`) or periodic (`false`): left, right, bottom, top.
#[derive(Clone, Copy, Debug)]
pub struct DomainView<'a> {
    /// Width [m].
    pub width: f64,
    /// Height [m].
    pub height: f64,
    /// Lattice spacing [m] (line thickness).
    pub spacing: f64,
    /// Left, right, bottom, top: solid (wall, inlet, outlet) or periodic.
    pub solid: [bool; 4],
    /// Fixed disks, drawn once.
    pub fixed: &'a [DiskView],
}

/// `/scene/domain`: the domain outline (solid sides a black core on a white halo, periodic
/// sides dashed grey) and the fixed disks, published once at t = 0 with an unlimited lifetime.
pub fn domain_update(d: &DomainView<'_>) -> SceneUpdate {
    let (w, h) = (d.width, d.height);
    let corners = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]];
    // Sides as corner pairs: left, right, bottom, top.
    let sides = [(3, 0), (1, 2), (0, 1), (2, 3)];
    let mut outline = SceneEntity {
        timestamp: Some(timestamp(0)),
        frame_id: FRAME.into(),
        id: "domain".into(),
        ..Default::default()
    };
    for solid in [true, false] {
        let points: Vec<Point3> = sides
            .iter()
            .zip(d.solid)
            .filter(|(_, s)| *s == solid)
            .flat_map(|((a, b), _)| {
                [corners[*a], corners[*b]].map(|[x, y]| Point3 { x, y, z: 0.0 })
            })
            .collect();
        if points.is_empty() {
            continue;
        }
        if solid {
            let origin = pose(0.0, 0.0, 0.0, 0.0);
            let w = 1.5 * d.spacing;
            outline.lines.extend(outlined(line_primitive::Type::LineList, origin, points, w));
        } else {
            // Dashed: each side cut into 20 dashes.
            let dashes = points
                .chunks(2)
                .flat_map(|ab| {
                    let (a, b) = (ab[0], ab[1]);
                    (0..20).flat_map(move |k| {
                        let at = |t: f64| Point3 {
                            x: a.x + t * (b.x - a.x),
                            y: a.y + t * (b.y - a.y),
                            z: 0.0,
                        };
                        [at(f64::from(k) / 20.0), at((f64::from(k) + 0.5) / 20.0)]
                    })
                })
                .collect();
            outline.lines.push(LinePrimitive {
                r#type: line_primitive::Type::LineList as i32,
                pose: Some(pose(0.0, 0.0, 0.0, 0.0)),
                thickness: d.spacing,
                scale_invariant: false,
                points: dashes,
                color: Some(PERIODIC),
                colors: Vec::new(),
                indices: Vec::new(),
            });
        }
    }
    let mut entities = vec![outline];
    if !d.fixed.is_empty() {
        let mut e = SceneEntity {
            timestamp: Some(timestamp(0)),
            frame_id: FRAME.into(),
            id: "fixed".into(),
            ..Default::default()
        };
        for disk in d.fixed {
            disk_primitives(disk, FIXED, &mut e, 0.0);
        }
        entities.push(e);
    }
    SceneUpdate { deletions: Vec::new(), entities }
}

/// `/fluid/grid`: packed float32 fields on a `cols × rows` grid, each value sampled at a
/// lattice cell of spacing `h` [m] every `stride` cells. The grid's cells are `stride·h` wide
/// and placed so each one is centred on the lattice cell it samples.
pub fn grid(ns: u64, names: &[&str], cols: usize, h: f64, stride: usize, data: Vec<u8>) -> Grid {
    let cell_stride = 4 * names.len() as u32;
    let cell = stride as f64 * h;
    let corner = 0.5 * h - 0.5 * cell;
    Grid {
        timestamp: Some(timestamp(ns)),
        frame_id: FRAME.into(),
        pose: Some(pose(corner, corner, 0.0, 0.0)),
        column_count: cols as u32,
        cell_size: Some(Vector2 { x: cell, y: cell }),
        row_stride: cols as u32 * cell_stride,
        cell_stride,
        fields: names
            .iter()
            .enumerate()
            .map(|(k, n)| PackedElementField {
                name: (*n).into(),
                offset: 4 * k as u32,
                r#type: packed_element_field::NumericType::Float32 as i32,
            })
            .collect(),
        data: data.into(),
    }
}

/// Severity of a `/log` message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    /// Informational.
    Info,
    /// Accuracy or convergence may suffer.
    Warning,
    /// The run failed.
    Error,
}

/// `/log`: a solver message from subsystem `name` (`lbm`, `ibm`, `dem`, `scenario`, `run`).
pub fn log(ns: u64, level: Level, name: &str, message: String) -> Log {
    let level = match level {
        Level::Info => log::Level::Info,
        Level::Warning => log::Level::Warning,
        Level::Error => log::Level::Error,
    };
    Log {
        timestamp: Some(timestamp(ns)),
        level: level as i32,
        message,
        name: name.into(),
        file: String::new(),
        line: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disk_orientation_is_a_rotation_about_z() {
        let d = DiskView { id: 3, position: [1.0, 2.0], radius: 0.5, angle: 1.0, force: None };
        let u = particles_update(5, &[d]);
        let q = u.entities[0].cylinders[0].pose.as_ref().and_then(|p| p.orientation).expect("q");
        assert!((q.z - 0.5f64.sin()).abs() < 1e-15 && (q.w - 0.5f64.cos()).abs() < 1e-15);
        assert_eq!(u.entities[0].id, "particle/3");
        assert!(u.entities[0].arrows.is_empty());
    }

    #[test]
    fn largest_force_arrow_is_two_diameters() {
        let a = DiskView {
            id: 0,
            position: [0.0; 2],
            radius: 1.0,
            angle: 0.0,
            force: Some([3.0, 4.0]),
        };
        let b = DiskView { force: Some([1.0, 0.0]), id: 1, ..a };
        let u = particles_update(0, &[a, b]);
        let arrow = |k: usize| {
            let a = &u.entities[k].arrows[0];
            a.shaft_length + a.head_length
        };
        assert!((arrow(0) - 4.0).abs() < 1e-12);
        assert!((arrow(1) - 0.8).abs() < 1e-12);
    }

    #[test]
    fn domain_draws_walls_and_periodic_sides_apart() {
        let d = DomainView {
            width: 2.0,
            height: 1.0,
            spacing: 0.1,
            solid: [false, false, true, true],
            fixed: &[],
        };
        let u = domain_update(&d);
        let lines = &u.entities[0].lines;
        // Walls (bottom and top): halo and core; periodic sides (left and right): 20 dashes each.
        assert_eq!(lines.len(), 3);
        assert_eq!((lines[0].points.len(), lines[1].points.len()), (4, 4));
        assert_eq!(lines[2].points.len(), 2 * 2 * 20);
    }

    /// WCAG 2 relative luminance of a colour.
    fn luminance(c: &Color) -> f64 {
        let lin = |v: f64| if v <= 0.04045 { v / 12.92 } else { ((v + 0.055) / 1.055).powf(2.4) };
        0.2126 * lin(c.r) + 0.7152 * lin(c.g) + 0.0722 * lin(c.b)
    }

    /// WCAG 2 contrast ratio of two luminances.
    fn contrast(a: f64, b: f64) -> f64 {
        (a.max(b) + 0.05) / (a.min(b) + 0.05)
    }

    #[test]
    fn outlines_stand_out_on_dark_and_light_themes_and_moving_disks_differ_from_fixed() {
        // The viewers' dark and light 3D backgrounds, and turbo's ends and middle.
        let behind = [
            0.08,
            0.93,
            luminance(&Color { r: 0.19, g: 0.07, b: 0.23, a: 1.0 }),
            luminance(&Color { r: 0.64, g: 0.99, b: 0.24, a: 1.0 }),
            luminance(&Color { r: 0.48, g: 0.02, b: 0.01, a: 1.0 }),
        ];
        let best = |lines: &[LinePrimitive], bg: f64| {
            lines
                .iter()
                .filter_map(|l| l.color.as_ref())
                .map(|c| contrast(luminance(c), bg))
                .fold(0.0, f64::max)
        };
        let disk = DiskView { id: 0, position: [0.0; 2], radius: 1.0, angle: 0.0, force: None };
        let moving = particles_update(0, &[disk]);
        let d =
            DomainView { width: 1.0, height: 1.0, spacing: 0.01, solid: [true; 4], fixed: &[disk] };
        let domain = domain_update(&d);
        for (what, lines) in [
            ("moving disk", &moving.entities[0].lines),
            ("walls", &domain.entities[0].lines),
            ("fixed disk", &domain.entities[1].lines),
        ] {
            for bg in behind {
                // WCAG's 3:1 for graphical objects (success criterion 1.4.11).
                assert!(best(lines, bg) >= 3.0, "{what} on luminance {bg}: {}", best(lines, bg));
            }
        }
        let fill = |u: &SceneUpdate, k: usize| u.entities[k].cylinders[0].color.expect("fill");
        let (m, f) = (fill(&moving, 0), fill(&domain, 1));
        assert!(
            contrast(luminance(&m), luminance(&f)) > 1.2
                || (m.r - f.r).abs() + (m.g - f.g).abs() > 0.5,
            "moving {m:?}, fixed {f:?}"
        );
        assert!(
            domain.entities[1]
                .lines
                .iter()
                .any(|l| l.r#type == line_primitive::Type::LineLoop as i32)
        );
    }

    #[test]
    fn many_disks_share_one_entity_at_a_fraction_of_the_bytes_with_the_same_outline_colours() {
        use foxglove::Encode;
        let disks: Vec<DiskView> = (0..=ONE_ENTITY_ABOVE as u32)
            .map(|k| DiskView {
                id: k,
                position: [0.01 * f64::from(k), 0.02],
                radius: 0.004,
                angle: 0.1 * f64::from(k),
                force: Some([1.0, f64::from(k)]),
            })
            .collect();
        let bytes = |u: &SceneUpdate| {
            let mut buf = Vec::new();
            u.encode(&mut buf).expect("encode");
            buf.len() as f64 / u.entities.iter().map(|e| e.cylinders.len()).sum::<usize>() as f64
        };
        let one = particles_update(7, &disks);
        let apart = particles_update(7, &disks[..ONE_ENTITY_ABOVE]);
        assert_eq!((one.entities.len(), apart.entities.len()), (1, ONE_ENTITY_ABOVE));
        let e = &one.entities[0];
        assert_eq!(e.id, "particles");
        let n = disks.len();
        assert_eq!((e.cylinders.len(), e.arrows.len(), e.lines[0].points.len()), (3 * n, n, 2 * n));
        // Per disk (three cylinders each here, one apart): under a fifth.
        assert!(3.0 * bytes(&one) < 0.2 * bytes(&apart), "{} {}", bytes(&one), bytes(&apart));
        // The outline strokes and the fill, as apart: halo, core, then the disk on top.
        let colours: Vec<Color> = e.cylinders[..3].iter().map(|c| c.color.expect("c")).collect();
        assert_eq!(colours, [HALO, CORE, MOVING]);
        let z = |k: usize| e.cylinders[k].pose.and_then(|p| p.position).expect("at").z;
        let size = |k: usize| e.cylinders[k].size.expect("size").x;
        assert!(z(0) < z(1) && z(1) < z(2) && size(0) > size(1) && size(1) > 2.0 * 0.004);
        assert!(size(2) < 2.0 * 0.004);
        // A rotation mark from the centre along the disk's angle, one radius long.
        let p = &e.lines[0].points;
        let (dx, dy) = (p[3].x - p[2].x, p[3].y - p[2].y);
        assert!((dy.atan2(dx) - 0.1).abs() < 1e-12 && (dx.hypot(dy) - 0.004).abs() < 1e-15);
    }

    #[test]
    fn grid_strides_match_the_fields() {
        let g = grid(0, &["speed", "ux"], 10, 0.5, 3, vec![0u8; 10 * 3 * 8]);
        assert_eq!((g.cell_stride, g.row_stride, g.column_count), (8, 80, 10));
        assert_eq!(g.fields[1].offset, 4);
        // Grid cell 0 spans [-0.5, 1.0): centred on lattice cell 0 at 0.25.
        let x = g.pose.and_then(|p| p.position).expect("pose").x;
        assert!((x + 0.5 * 1.5 - 0.25).abs() < 1e-12, "{x}");
    }
}
