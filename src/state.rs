//! A run's state as named arrays, the contents of a checkpoint.
//!
//! Each solver type that carries something from one step to the next lists it in one method
//! taking a [`Visit`], which both saves ([`Saver`]) and restores ([`Restorer`]): the two
//! directions are the same code, so they cannot drift apart. A restore goes into a run freshly
//! built from the same scenario, whose arrays already have their lengths: a saved array of
//! another length, a missing one, or one left over is an error that names it. What can be
//! recomputed from the saved state (a covered-cell map, a neighbour grid) is not saved.
//!
//! No I/O here: the file (its header, version, checksum) is `output::checkpoint`'s.

use std::collections::BTreeMap;

use thiserror::Error;

/// The values of one saved array.
#[derive(Clone, Debug, PartialEq)]
pub enum Values {
    /// 64-bit floats, bit for bit.
    F64(Vec<f64>),
    /// 32-bit floats, bit for bit.
    F32(Vec<f32>),
    /// Unsigned integers (counters, indices, flags).
    U64(Vec<u64>),
}

impl Values {
    /// The element type's name (`f64`, `f32`, `u64`).
    pub fn kind(&self) -> &'static str {
        match self {
            Values::F64(_) => "f64",
            Values::F32(_) => "f32",
            Values::U64(_) => "u64",
        }
    }

    /// Number of values.
    pub fn len(&self) -> usize {
        match self {
            Values::F64(v) => v.len(),
            Values::F32(v) => v.len(),
            Values::U64(v) => v.len(),
        }
    }

    /// `true` when there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A run's state: named arrays in the order they were saved.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct State {
    /// The arrays, each name once.
    pub entries: Vec<(String, Values)>,
}

/// Why a saved state does not fit the run it is restored into.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum StateError {
    /// The run has an array the state lacks.
    #[error("the checkpoint has no `{0}`")]
    Missing(String),
    /// The state has an array the run does not.
    #[error("the checkpoint has `{0}`, which this run does not carry")]
    Unexpected(String),
    /// The same name twice.
    #[error("the checkpoint has `{0}` twice")]
    Duplicate(String),
    /// Another element type.
    #[error("`{name}` holds {found} values, this run keeps {expected}")]
    Kind {
        /// The array.
        name: String,
        /// The run's element type.
        expected: &'static str,
        /// The state's.
        found: &'static str,
    },
    /// Another length.
    #[error("`{name}` holds {found} values, this run has {expected}")]
    Length {
        /// The array.
        name: String,
        /// The run's length.
        expected: usize,
        /// The state's.
        found: usize,
    },
    /// A value out of its range (an index past the end, a flag not 0 or 1).
    #[error("`{name}`: {reason}")]
    Invalid {
        /// The array.
        name: String,
        /// What is wrong.
        reason: String,
    },
}

/// One pass over a type's state, saving or restoring it.
///
/// Methods on slices are for arrays whose length the run fixes (populations, one value per
/// disk, scalars as one-element slices); methods on `Vec`s for arrays whose length varies
/// (contact histories). A restorer writes the saved values in place, or records the first
/// mismatch and leaves the value as it is ([`Restorer::finish`] reports it).
pub trait Visit {
    /// Whether this pass restores (after it, converted forms must be written back).
    fn restoring(&self) -> bool;
    /// A fixed-length array of `f64`.
    fn f64s(&mut self, name: &str, v: &mut [f64]);
    /// A fixed-length array of `f32`.
    fn f32s(&mut self, name: &str, v: &mut [f32]);
    /// A fixed-length array of `u64`.
    fn u64s(&mut self, name: &str, v: &mut [u64]);
    /// A variable-length array of `f64`.
    fn f64_vec(&mut self, name: &str, v: &mut Vec<f64>);
    /// A variable-length array of `u64`.
    fn u64_vec(&mut self, name: &str, v: &mut Vec<u64>);
    /// Records a value that does not fit (restoring only).
    fn invalid(&mut self, name: &str, reason: String);

    /// One `f64`.
    fn f64(&mut self, name: &str, v: &mut f64) {
        self.f64s(name, std::slice::from_mut(v));
    }

    /// One `u64`.
    fn u64(&mut self, name: &str, v: &mut u64) {
        self.u64s(name, std::slice::from_mut(v));
    }

    /// One flag, saved as 0 or 1.
    fn flag(&mut self, name: &str, v: &mut bool) {
        let mut x = u64::from(*v);
        self.u64(name, &mut x);
        if self.restoring() {
            match x {
                0 | 1 => *v = x == 1,
                _ => self.invalid(name, format!("a flag of {x}, not 0 or 1")),
            }
        }
    }

    /// One `u32`, saved widened.
    fn u32(&mut self, name: &str, v: &mut u32) {
        let mut x = u64::from(*v);
        self.u64(name, &mut x);
        if self.restoring() {
            match u32::try_from(x) {
                Ok(y) => *v = y,
                Err(_) => self.invalid(name, format!("{x} does not fit 32 bits")),
            }
        }
    }
}

/// Collects a state.
#[derive(Debug, Default)]
pub struct Saver {
    state: State,
}

impl Saver {
    /// An empty state.
    pub fn new() -> Self {
        Saver::default()
    }

    /// The state collected.
    pub fn finish(self) -> State {
        self.state
    }

    fn push(&mut self, name: &str, v: Values) {
        self.state.entries.push((name.to_string(), v));
    }
}

impl Visit for Saver {
    fn restoring(&self) -> bool {
        false
    }
    fn f64s(&mut self, name: &str, v: &mut [f64]) {
        self.push(name, Values::F64(v.to_vec()));
    }
    fn f32s(&mut self, name: &str, v: &mut [f32]) {
        self.push(name, Values::F32(v.to_vec()));
    }
    fn u64s(&mut self, name: &str, v: &mut [u64]) {
        self.push(name, Values::U64(v.to_vec()));
    }
    fn f64_vec(&mut self, name: &str, v: &mut Vec<f64>) {
        self.push(name, Values::F64(v.clone()));
    }
    fn u64_vec(&mut self, name: &str, v: &mut Vec<u64>) {
        self.push(name, Values::U64(v.clone()));
    }
    fn invalid(&mut self, _name: &str, _reason: String) {}
}

/// Writes a saved state back into a run built from the same scenario.
#[derive(Debug)]
pub struct Restorer {
    entries: BTreeMap<String, Values>,
    error: Option<StateError>,
}

impl Restorer {
    /// A restorer of `state`; a name saved twice is an error at [`Restorer::finish`].
    pub fn new(state: State) -> Self {
        let mut entries = BTreeMap::new();
        let mut error = None;
        for (name, v) in state.entries {
            if entries.contains_key(&name) {
                error.get_or_insert(StateError::Duplicate(name.clone()));
            }
            entries.insert(name, v);
        }
        Restorer { entries, error }
    }

    /// The first mismatch, or one of the arrays nothing asked for.
    pub fn finish(self) -> Result<(), StateError> {
        if let Some(e) = self.error {
            return Err(e);
        }
        match self.entries.into_keys().next() {
            Some(name) => Err(StateError::Unexpected(name)),
            None => Ok(()),
        }
    }

    fn fail(&mut self, e: StateError) {
        self.error.get_or_insert(e);
    }

    fn take(&mut self, name: &str) -> Option<Values> {
        let v = self.entries.remove(name);
        if v.is_none() {
            self.fail(StateError::Missing(name.to_string()));
        }
        v
    }

    fn kind(&mut self, name: &str, expected: &'static str, found: &Values) {
        self.fail(StateError::Kind { name: name.to_string(), expected, found: found.kind() });
    }

    fn fixed<T: Copy>(&mut self, name: &str, dst: &mut [T], src: &[T]) {
        if src.len() == dst.len() {
            dst.copy_from_slice(src);
        } else {
            let (expected, found) = (dst.len(), src.len());
            self.fail(StateError::Length { name: name.to_string(), expected, found });
        }
    }
}

impl Visit for Restorer {
    fn restoring(&self) -> bool {
        true
    }
    fn f64s(&mut self, name: &str, v: &mut [f64]) {
        match self.take(name) {
            Some(Values::F64(x)) => self.fixed(name, v, &x),
            Some(other) => self.kind(name, "f64", &other),
            None => {}
        }
    }
    fn f32s(&mut self, name: &str, v: &mut [f32]) {
        match self.take(name) {
            Some(Values::F32(x)) => self.fixed(name, v, &x),
            Some(other) => self.kind(name, "f32", &other),
            None => {}
        }
    }
    fn u64s(&mut self, name: &str, v: &mut [u64]) {
        match self.take(name) {
            Some(Values::U64(x)) => self.fixed(name, v, &x),
            Some(other) => self.kind(name, "u64", &other),
            None => {}
        }
    }
    fn f64_vec(&mut self, name: &str, v: &mut Vec<f64>) {
        match self.take(name) {
            Some(Values::F64(x)) => *v = x,
            Some(other) => self.kind(name, "f64", &other),
            None => {}
        }
    }
    fn u64_vec(&mut self, name: &str, v: &mut Vec<u64>) {
        match self.take(name) {
            Some(Values::U64(x)) => *v = x,
            Some(other) => self.kind(name, "u64", &other),
            None => {}
        }
    }
    fn invalid(&mut self, name: &str, reason: String) {
        self.fail(StateError::Invalid { name: name.to_string(), reason });
    }
}

/// Visits a variable-length list of 2-vectors as one flat `f64` array (`x0, y0, x1, …`).
pub fn pairs(v: &mut dyn Visit, name: &str, list: &mut Vec<[f64; 2]>) {
    let mut flat: Vec<f64> = list.iter().flatten().copied().collect();
    v.f64_vec(name, &mut flat);
    if v.restoring() {
        if !flat.len().is_multiple_of(2) {
            v.invalid(name, format!("{} values, not pairs", flat.len()));
            return;
        }
        *list = flat.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Thing {
        fixed: [f64; 3],
        count: u64,
        list: Vec<[f64; 2]>,
        on: bool,
    }

    impl Thing {
        fn visit(&mut self, v: &mut dyn Visit) {
            v.f64s("fixed", &mut self.fixed);
            v.u64("count", &mut self.count);
            pairs(v, "list", &mut self.list);
            v.flag("on", &mut self.on);
        }
    }

    fn saved() -> State {
        let mut a = Thing {
            fixed: [1.0, -0.0, f64::MIN_POSITIVE],
            count: 7,
            list: vec![[1.5, 2.5]],
            on: true,
        };
        let mut s = Saver::new();
        a.visit(&mut s);
        s.finish()
    }

    #[test]
    fn a_state_restores_bit_for_bit_into_a_fresh_value() {
        let mut b = Thing { fixed: [0.0; 3], count: 0, list: Vec::new(), on: false };
        let mut r = Restorer::new(saved());
        b.visit(&mut r);
        r.finish().expect("ok");
        assert_eq!(b.fixed.map(f64::to_bits), [1.0, -0.0, f64::MIN_POSITIVE].map(f64::to_bits));
        assert_eq!((b.count, b.list, b.on), (7, vec![[1.5, 2.5]], true));
    }

    #[test]
    fn a_state_that_does_not_fit_names_the_array() {
        let mut state = saved();
        state.entries[0].1 = Values::F64(vec![1.0; 4]);
        let mut b = Thing { fixed: [0.0; 3], count: 0, list: Vec::new(), on: false };
        let mut r = Restorer::new(state.clone());
        b.visit(&mut r);
        let e = r.finish().expect_err("refused");
        assert_eq!(e, StateError::Length { name: "fixed".into(), expected: 3, found: 4 });
        assert_eq!(b.fixed, [0.0; 3], "a mismatched array is left alone");

        state.entries[0].1 = Values::U64(vec![1; 3]);
        let mut r = Restorer::new(state.clone());
        b.visit(&mut r);
        assert!(matches!(r.finish(), Err(StateError::Kind { expected: "f64", found: "u64", .. })));

        let mut extra = saved();
        extra.entries.push(("other".into(), Values::U64(vec![])));
        let mut r = Restorer::new(extra);
        b.visit(&mut r);
        assert_eq!(r.finish(), Err(StateError::Unexpected("other".into())));

        let mut short = saved();
        short.entries.remove(1);
        let mut r = Restorer::new(short);
        b.visit(&mut r);
        assert_eq!(r.finish(), Err(StateError::Missing("count".into())));

        let mut bad = saved();
        bad.entries[3].1 = Values::U64(vec![2]);
        let mut r = Restorer::new(bad);
        b.visit(&mut r);
        assert!(matches!(r.finish(), Err(StateError::Invalid { .. })));
    }
}
