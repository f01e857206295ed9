//! Lagrangian markers on the disks' surfaces, as a structure of arrays.

use crate::math::Vec2;

/// Default marker count of a disk: `⌈π D/h⌉` (marker spacing ≈ h; Uhlmann 2005, Wang et al.
/// 2008, Breugem 2012 all use Δs/h ≈ 1).
pub fn default_count(diameter_cells: f64) -> usize {
    (std::f64::consts::PI * diameter_cells).ceil().max(3.0) as usize
}

/// Markers of all disks, stored per quantity; each disk owns a contiguous range.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Markers {
    /// Index of the disk each marker belongs to.
    pub body: Vec<usize>,
    /// Offset from the disk centre (lattice units), rotating with the disk.
    pub offset: Vec<Vec2>,
    /// Arc length each marker stands for (lattice units).
    pub ds: Vec<f64>,
    /// First marker of each disk, plus a final end index.
    pub ranges: Vec<usize>,
}

impl Markers {
    /// `counts[k]` markers evenly spaced on disk `k` of radius `radii[k]` (lattice units).
    pub fn on_disks(radii: &[f64], counts: &[usize]) -> Self {
        let mut m = Markers::default();
        for (k, (&r, &n)) in radii.iter().zip(counts).enumerate() {
            m.ranges.push(m.body.len());
            let ds = 2.0 * std::f64::consts::PI * r / n as f64;
            for l in 0..n {
                let a = 2.0 * std::f64::consts::PI * l as f64 / n as f64;
                m.body.push(k);
                m.offset.push(Vec2::new(r * a.cos(), r * a.sin()));
                m.ds.push(ds);
            }
        }
        m.ranges.push(m.body.len());
        m
    }

    /// Number of markers.
    pub fn len(&self) -> usize {
        self.body.len()
    }

    /// `true` when there are none.
    pub fn is_empty(&self) -> bool {
        self.body.is_empty()
    }

    /// Marker spacing of disk `k` in cells (`Δs/h`).
    pub fn spacing(&self, k: usize) -> f64 {
        self.ds[self.ranges[k]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markers_cover_the_circumference() {
        let m = Markers::on_disks(&[12.5, 3.0], &[default_count(25.0), 10]);
        assert_eq!(m.ranges, vec![0, 79, 89]);
        let perimeter: f64 = m.ds[..79].iter().sum();
        assert!((perimeter - 2.0 * std::f64::consts::PI * 12.5).abs() < 1e-12);
        assert!((m.spacing(0) - 0.994).abs() < 1e-3);
        assert!(m.offset[79..].iter().all(|o| (o.norm() - 3.0).abs() < 1e-14));
    }
}
