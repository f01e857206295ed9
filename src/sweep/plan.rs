//! What a sweep varies: axes of override values and their cartesian product.

use super::SweepError;

/// Most runs one sweep may plan.
pub const MAX_POINTS: usize = 1000;

/// One varied scenario key and the values it takes, as `--set` would read them (JSON, or a
/// bare string).
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// Dotted scenario key (`domain.spacing`, `coupling.method`, …).
    pub key: String,
    /// The values, in the order given.
    pub values: Vec<String>,
}

impl Axis {
    /// Parses `KEY=V1,V2,…`. Commas inside brackets, braces or quotes do not split, so
    /// `fluid.body_force=[25,0],[50,0]` has two values.
    pub fn parse(spec: &str) -> Result<Axis, SweepError> {
        let (key, raw) = spec.split_once('=').ok_or_else(|| SweepError::Axis {
            spec: spec.into(),
            why: "not of the form KEY=V1,V2,…".into(),
        })?;
        let key = key.trim();
        if key.is_empty() || key.split('.').any(str::is_empty) {
            return Err(SweepError::Axis { spec: spec.into(), why: "empty key".into() });
        }
        let values = split_top_level(raw)?;
        if values.is_empty() || values.iter().any(String::is_empty) {
            return Err(SweepError::Axis { spec: spec.into(), why: "an empty value".into() });
        }
        for (i, v) in values.iter().enumerate() {
            if values[..i].contains(v) {
                return Err(SweepError::Axis {
                    spec: spec.into(),
                    why: format!("value `{v}` given twice"),
                });
            }
        }
        Ok(Axis { key: key.to_string(), values })
    }
}

/// Splits at commas outside `[]`, `{}` and `"…"`, trimming each part.
fn split_top_level(raw: &str) -> Result<Vec<String>, SweepError> {
    let mut out = Vec::new();
    let (mut depth, mut quoted, mut escaped) = (0i32, false, false);
    let mut cur = String::new();
    for c in raw.chars() {
        if quoted {
            cur.push(c);
            match (escaped, c) {
                (true, _) => escaped = false,
                (false, '\\') => escaped = true,
                (false, '"') => quoted = false,
                _ => {}
            }
            continue;
        }
        match c {
            '"' => quoted = true,
            '[' | '{' => depth += 1,
            ']' | '}' => depth -= 1,
            ',' if depth == 0 => {
                out.push(cur.trim().to_string());
                cur.clear();
                continue;
            }
            _ => {}
        }
        if depth < 0 {
            return Err(SweepError::Axis { spec: raw.into(), why: "unbalanced brackets".into() });
        }
        cur.push(c);
    }
    if depth != 0 || quoted {
        return Err(SweepError::Axis {
            spec: raw.into(),
            why: "unbalanced brackets or quotes".into(),
        });
    }
    out.push(cur.trim().to_string());
    Ok(out)
}

/// One run of the sweep: a value for every axis, in axis order.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    /// Position in the plan (0-based).
    pub index: usize,
    /// `(key, value)` per axis.
    pub settings: Vec<(String, String)>,
}

impl Point {
    /// The settings as `--set` assignments.
    pub fn assignments(&self) -> Vec<String> {
        self.settings.iter().map(|(k, v)| format!("{k}={v}")).collect()
    }

    /// The value this point gives `key`, if it varies it.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.settings.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    /// `k=v k=v`, for tables and messages.
    pub fn label(&self) -> String {
        self.assignments().join(" ")
    }
}

/// The cartesian product of the axes, the last axis varying fastest. Two axes may not name the
/// same key, and the product may not exceed [`MAX_POINTS`].
pub fn product(axes: &[Axis]) -> Result<Vec<Point>, SweepError> {
    if axes.is_empty() {
        return Err(SweepError::Axis { spec: String::new(), why: "nothing to vary".into() });
    }
    for (i, a) in axes.iter().enumerate() {
        if axes[..i].iter().any(|b| b.key == a.key) {
            return Err(SweepError::Axis { spec: a.key.clone(), why: "key varied twice".into() });
        }
    }
    let total = axes.iter().try_fold(1usize, |n, a| n.checked_mul(a.values.len()));
    match total {
        Some(n) if n <= MAX_POINTS => {}
        _ => return Err(SweepError::TooManyPoints { limit: MAX_POINTS }),
    }
    let mut points = vec![Vec::new()];
    for a in axes {
        points = points
            .into_iter()
            .flat_map(|p: Vec<(String, String)>| {
                a.values.iter().map(move |v| {
                    let mut q = p.clone();
                    q.push((a.key.clone(), v.clone()));
                    q
                })
            })
            .collect();
    }
    Ok(points.into_iter().enumerate().map(|(index, settings)| Point { index, settings }).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_split_at_top_level_commas_only() {
        let a = Axis::parse("fluid.body_force=[25,0], [50,0]").expect("test value");
        assert_eq!(a.key, "fluid.body_force");
        assert_eq!(a.values, vec!["[25,0]", "[50,0]"]);
        let b = Axis::parse(r#"name="a,b",c"#).expect("test value");
        assert_eq!(b.values, vec![r#""a,b""#, "c"]);
    }

    #[test]
    fn malformed_axes_are_refused() {
        for bad in ["nokey", "=1,2", "a..b=1", "a=1,,2", "a=[1,2", "a=1,1", "a=\"x"] {
            assert!(Axis::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_product_varies_the_last_axis_fastest() {
        let axes = [
            Axis::parse("a=1,2").expect("test value"),
            Axis::parse("b=x,y,z").expect("test value"),
        ];
        let p = product(&axes).expect("test value");
        assert_eq!(p.len(), 6);
        assert_eq!(p[0].label(), "a=1 b=x");
        assert_eq!(p[2].label(), "a=1 b=z");
        assert_eq!(p[3].label(), "a=2 b=x");
        assert_eq!(p[5].get("b"), Some("z"));
        assert!(product(&[axes[0].clone(), axes[0].clone()]).is_err());
        let big = Axis::parse(&format!(
            "a={}",
            (0..40).map(|i| i.to_string()).collect::<Vec<_>>().join(",")
        ))
        .expect("test value");
        let big2 = Axis { key: "b".into(), ..big.clone() };
        assert!(matches!(product(&[big, big2]), Err(SweepError::TooManyPoints { .. })));
    }
}
