//! The spark store: one column per attribute (structure of arrays).

use std::mem::size_of;

use ff_grid::{D2, Dim, Real};

/// Which population a spark belongs to (Fig. 4 of Kim 2023).
///
/// A spark is *dispersed* (drawn pink in the paper) when its chaotic-advection term
/// exceeded the velocity it had before that term; otherwise it is *near-flame* (blue).
/// Forces do not read or write it; the step that applies the chaos term sets it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[repr(u8)]
pub enum SparkKind {
    /// Follows the flame (the default for a new spark).
    #[default]
    NearFlame = 0,
    /// Thrown out of the flame into cooler air.
    Dispersed = 1,
}

/// What an emitter hands to [`SparkSet::push`]: the attributes a spark is born with.
///
/// The normalised temperature starts at 0 (it is gathered from the grid at the next
/// force evaluation), the age at 0 and the kind at [`SparkKind::NearFlame`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewSpark<D: Dim = D2> {
    /// Unique, never reused identifier (the caller's contract: the set does not check it).
    pub id: u64,
    /// Position in domain units.
    pub position: D,
    /// Velocity in domain units per second.
    pub velocity: D,
    /// Radius in domain units.
    pub radius: Real,
    /// Initial lifetime `eta` of eq. 11 (dimensionless; 1.0 makes
    /// [`VaryingBuoyancy`](crate::VaryingBuoyancy) equal to static buoyancy).
    pub eta: Real,
}

/// Mutable views of every spark column except the ids (which stay read-only, since an id
/// is never changed), borrowed at once from [`SparkSet::columns_mut`]. All slices have the
/// set's length and share its indexing.
#[derive(Debug)]
pub struct SparkColumnsMut<'a, D: Dim = D2> {
    /// Unique spark identifiers, read-only.
    pub ids: &'a [u64],
    /// Positions, domain units.
    pub position: &'a mut [D],
    /// Velocities, domain units per second.
    pub velocity: &'a mut [D],
    /// Radii, domain units.
    pub radius: &'a mut [Real],
    /// Normalised temperatures `T_i` in `[0, 1]`.
    pub temperature: &'a mut [Real],
    /// Lifetimes `eta` (eq. 11).
    pub eta: &'a mut [Real],
    /// Ages, seconds.
    pub age: &'a mut [Real],
    /// Near-flame or dispersed.
    pub kind: &'a mut [SparkKind],
}

/// A per-spark `f32` column that a force declares
/// ([`SparkForce::state_columns`](crate::SparkForce::state_columns)): its name and the
/// value a new spark starts with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateColumn {
    /// The column's name, as exports and checkpoints spell it (`ember_temperature`).
    pub name: &'static str,
    /// The value a spark gets when it is pushed (NaN is allowed: "not set yet", for a
    /// force that initialises its state at the spark's first step).
    pub initial: Real,
}

/// One named per-spark column kept in a [`SparkSet`] beside the built-in ones.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Extra {
    pub(crate) name: String,
    pub(crate) initial: Real,
    pub(crate) data: Vec<Real>,
}

/// Mutable access to the named columns of a [`SparkSet`], by name; what
/// [`SparkForce::update_state`](crate::SparkForce::update_state) gets.
#[derive(Debug)]
pub struct StateColumns<'a>(pub(crate) &'a mut [Extra]);

impl StateColumns<'_> {
    /// No columns (for calling a force's `update_state` by hand, in a test or a bench).
    #[must_use]
    pub fn empty() -> Self {
        StateColumns(&mut [])
    }

    /// The column named `name`, if the set has one.
    #[must_use]
    pub fn get(&self, name: &str) -> Option<&[Real]> {
        self.0.iter().find(|c| c.name == name).map(|c| &c.data[..])
    }

    /// The column named `name`, mutably, if the set has one.
    pub fn get_mut(&mut self, name: &str) -> Option<&mut [Real]> {
        self.0.iter_mut().find(|c| c.name == name).map(|c| &mut c.data[..])
    }
}

/// Every live spark, stored as a structure of arrays.
///
/// Each attribute is its own `Vec`, so that a force touching positions and velocities
/// streams through exactly those bytes and a parallel loop splits each column into
/// contiguous chunks. All columns always have the same length; index `i` in one is the
/// same spark in every other.
///
/// # Memory
///
/// [`SparkSet::BYTES_PER_SPARK`] = 41 bytes per live spark: id (`u64`, 8), position and
/// velocity (two `Vec2`, 8 each; `Vec3` in 3D, 12 each, 49 bytes), radius, temperature, lifetime and age (`f32`, 4 each)
/// and the kind (`u8`, 1). A million sparks are 41 MB plus whatever capacity the
/// columns hold in reserve. [`ForceSet`](crate::ForceSet) keeps another
/// [`ForceSet::SCRATCH_BYTES_PER_SPARK`](crate::ForceSet::SCRATCH_BYTES_PER_SPARK) of
/// per-step scratch per spark.
///
/// # Force-owned columns
///
/// Beside the built-in columns a set holds any number of named `f32` columns
/// ([`SparkSet::add_column`]; a force declares its own through
/// [`SparkForce::state_columns`](crate::SparkForce::state_columns)). They are pushed,
/// removed, reordered and cleared with the others, so index `i` is spark `i` in them too.
///
/// ```
/// use ff_forces::{NewSpark, SparkSet, Vector};
///
/// let mut sparks = SparkSet::new();
/// sparks.add_column("charge", 1.5);
/// for id in 0..3 {
///     sparks.push(NewSpark { id, position: Vector::ZERO, velocity: Vector::ZERO, radius: 0.01, eta: 1.0 });
/// }
/// sparks.column_mut("charge").unwrap()[1] = 7.0;
/// sparks.retain_mask(&[true, true, false]);
/// assert_eq!(sparks.column("charge").unwrap(), &[1.5, 7.0]);
/// assert_eq!(sparks.column_names().collect::<Vec<_>>(), ["charge"]);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SparkSet<D: Dim = D2> {
    pub(crate) id: Vec<u64>,
    pub(crate) position: Vec<D>,
    pub(crate) velocity: Vec<D>,
    pub(crate) radius: Vec<Real>,
    pub(crate) temperature: Vec<Real>,
    pub(crate) eta: Vec<Real>,
    pub(crate) age: Vec<Real>,
    pub(crate) kind: Vec<SparkKind>,
    pub(crate) extra: Vec<Extra>,
}

impl<D: Dim> Default for SparkSet<D> {
    fn default() -> Self {
        Self::with_capacity(0)
    }
}

impl<D: Dim> SparkSet<D> {
    /// Bytes of column storage per live spark: the sum of the element sizes of all eight
    /// columns (41 in 2D: 8 + 2 x 8 + 4 x 4 + 1; 49 in 3D, whose vectors are 12 bytes).
    pub const BYTES_PER_SPARK: usize =
        size_of::<u64>() + 2 * size_of::<D>() + 4 * size_of::<Real>() + size_of::<SparkKind>();

    /// An empty set.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty set with room for `n` sparks in every column.
    #[must_use]
    pub fn with_capacity(n: usize) -> Self {
        Self {
            id: Vec::with_capacity(n),
            position: Vec::with_capacity(n),
            velocity: Vec::with_capacity(n),
            radius: Vec::with_capacity(n),
            temperature: Vec::with_capacity(n),
            eta: Vec::with_capacity(n),
            age: Vec::with_capacity(n),
            kind: Vec::with_capacity(n),
            extra: Vec::new(),
        }
    }

    /// Adds a named `f32` column, every live spark holding `initial` in it, and every
    /// spark pushed later too. A column of that name already there is kept as it is.
    pub fn add_column(&mut self, name: &str, initial: Real) {
        if self.extra.iter().any(|c| c.name == name) {
            return;
        }
        let mut data = Vec::with_capacity(self.id.capacity());
        data.resize(self.len(), initial);
        self.extra.push(Extra { name: name.to_owned(), initial, data });
    }

    /// The column named `name`, if there is one.
    #[must_use]
    pub fn column(&self, name: &str) -> Option<&[Real]> {
        self.extra.iter().find(|c| c.name == name).map(|c| &c.data[..])
    }

    /// The column named `name`, mutably, if there is one.
    pub fn column_mut(&mut self, name: &str) -> Option<&mut [Real]> {
        self.extra.iter_mut().find(|c| c.name == name).map(|c| &mut c.data[..])
    }

    /// The value sparks pushed later get in the column named `name`.
    #[must_use]
    pub fn column_initial(&self, name: &str) -> Option<Real> {
        self.extra.iter().find(|c| c.name == name).map(|c| c.initial)
    }

    /// The names of the named columns, in the order they were added.
    pub fn column_names(&self) -> impl Iterator<Item = &str> {
        self.extra.iter().map(|c| c.name.as_str())
    }

    /// The named columns, `(name, values)`, in the order they were added.
    pub fn named_columns(&self) -> impl Iterator<Item = (&str, &[Real])> {
        self.extra.iter().map(|c| (c.name.as_str(), &c.data[..]))
    }

    /// Replaces the values of the named column `name` (adding it, with `initial` for
    /// later sparks, if it is not there). For restoring a saved set.
    ///
    /// # Panics
    ///
    /// When `values.len()` is not the spark count.
    pub fn set_column(&mut self, name: &str, initial: Real, values: Vec<Real>) {
        assert_eq!(values.len(), self.len(), "set_column: one value per spark");
        match self.extra.iter_mut().find(|c| c.name == name) {
            Some(c) => c.data = values,
            None => self.extra.push(Extra { name: name.to_owned(), initial, data: values }),
        }
    }

    /// Bytes of column storage per live spark: [`SparkSet::BYTES_PER_SPARK`] plus four
    /// for each named column.
    #[must_use]
    pub fn bytes_per_spark(&self) -> usize {
        Self::BYTES_PER_SPARK + self.extra.len() * size_of::<Real>()
    }

    /// Number of live sparks.
    #[inline]
    #[must_use]
    pub fn len(&self) -> usize {
        self.id.len()
    }

    /// Whether there are no sparks.
    #[inline]
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }

    /// Reserves room for `additional` more sparks in every column.
    pub fn reserve(&mut self, additional: usize) {
        self.id.reserve(additional);
        self.position.reserve(additional);
        self.velocity.reserve(additional);
        self.radius.reserve(additional);
        self.temperature.reserve(additional);
        self.eta.reserve(additional);
        self.age.reserve(additional);
        self.kind.reserve(additional);
        for c in &mut self.extra {
            c.data.reserve(additional);
        }
    }

    /// Appends a spark: temperature 0, age 0, [`SparkKind::NearFlame`].
    pub fn push(&mut self, spark: NewSpark<D>) {
        self.id.push(spark.id);
        self.position.push(spark.position);
        self.velocity.push(spark.velocity);
        self.radius.push(spark.radius);
        self.temperature.push(0.0);
        self.eta.push(spark.eta);
        self.age.push(0.0);
        self.kind.push(SparkKind::NearFlame);
        for c in &mut self.extra {
            c.data.push(c.initial);
        }
    }

    /// Removes every spark (capacity is kept).
    pub fn clear(&mut self) {
        self.id.clear();
        self.position.clear();
        self.velocity.clear();
        self.radius.clear();
        self.temperature.clear();
        self.eta.clear();
        self.age.clear();
        self.kind.clear();
        for c in &mut self.extra {
            c.data.clear();
        }
    }

    /// Unique spark identifiers.
    #[inline]
    #[must_use]
    pub fn ids(&self) -> &[u64] {
        &self.id
    }

    /// Positions, domain units.
    #[inline]
    #[must_use]
    pub fn positions(&self) -> &[D] {
        &self.position
    }

    /// Velocities, domain units per second.
    #[inline]
    #[must_use]
    pub fn velocities(&self) -> &[D] {
        &self.velocity
    }

    /// Radii, domain units.
    #[inline]
    #[must_use]
    pub fn radii(&self) -> &[Real] {
        &self.radius
    }

    /// Normalised temperatures `T_i = clamp(T(x_i) / T_max, 0, 1)`, as gathered by the
    /// last [`ForceSet::compute`](crate::ForceSet::compute) (0 for a spark pushed since).
    #[inline]
    #[must_use]
    pub fn temperatures(&self) -> &[Real] {
        &self.temperature
    }

    /// Lifetimes `eta` (eq. 11).
    #[inline]
    #[must_use]
    pub fn etas(&self) -> &[Real] {
        &self.eta
    }

    /// Ages, seconds.
    #[inline]
    #[must_use]
    pub fn ages(&self) -> &[Real] {
        &self.age
    }

    /// Near-flame or dispersed, per spark.
    #[inline]
    #[must_use]
    pub fn kinds(&self) -> &[SparkKind] {
        &self.kind
    }

    /// Every column at once: the ids read-only, all others mutably.
    #[must_use]
    pub fn columns_mut(&mut self) -> SparkColumnsMut<'_, D> {
        SparkColumnsMut {
            ids: &self.id,
            position: &mut self.position,
            velocity: &mut self.velocity,
            radius: &mut self.radius,
            temperature: &mut self.temperature,
            eta: &mut self.eta,
            age: &mut self.age,
            kind: &mut self.kind,
        }
    }

    /// Swaps the position and velocity columns with `positions` and `velocities`: a pass
    /// that wrote every spark's new position and velocity into other buffers (reading the
    /// old ones) hands them in and gets the old buffers back, to reuse (no copy, no
    /// allocation).
    ///
    /// # Panics
    ///
    /// When either buffer's length is not the spark count.
    pub fn swap_motion(&mut self, positions: &mut Vec<D>, velocities: &mut Vec<D>) {
        assert!(
            positions.len() == self.len() && velocities.len() == self.len(),
            "swap_motion: one position and one velocity per spark"
        );
        std::mem::swap(&mut self.position, positions);
        std::mem::swap(&mut self.velocity, velocities);
    }

    /// Keeps spark `i` exactly where `keep[i]` is true and returns how many were removed.
    ///
    /// The survivors keep their relative order (a stable, in-place compaction): O(n), no
    /// allocation.
    ///
    /// # Panics
    ///
    /// When `keep.len() != self.len()`.
    pub fn retain_mask(&mut self, keep: &[bool]) -> usize {
        let n = self.len();
        assert_eq!(keep.len(), n, "retain_mask: mask length must equal the spark count");
        // Sparks before the first one removed stay where they are.
        let Some(first) = keep.iter().position(|&k| !k) else {
            return 0;
        };
        let keep = &keep[first..];
        let Self { id, position, velocity, radius, temperature, eta, age, kind, extra } = self;
        if !ff_grid::par::runs_parallel(n - first) {
            compact(id, first, keep);
            compact(position, first, keep);
            compact(velocity, first, keep);
            compact(radius, first, keep);
            compact(temperature, first, keep);
            compact(eta, first, keep);
            compact(age, first, keep);
            compact(kind, first, keep);
            for c in extra.iter_mut() {
                compact(&mut c.data, first, keep);
            }
        } else {
            // The columns are independent, and each is compacted in order by one task: the
            // same result on any number of threads.
            #[cfg(feature = "parallel")]
            rayon::scope(|s| {
                s.spawn(|_| compact(id, first, keep));
                s.spawn(|_| compact(position, first, keep));
                s.spawn(|_| compact(velocity, first, keep));
                s.spawn(|_| compact(radius, first, keep));
                s.spawn(|_| compact(temperature, first, keep));
                s.spawn(|_| compact(eta, first, keep));
                s.spawn(|_| compact(age, first, keep));
                for c in extra.iter_mut() {
                    s.spawn(|_| compact(&mut c.data, first, keep));
                }
                compact(kind, first, keep);
            });
        }
        n - self.len()
    }

    /// Permutes every column: afterwards spark `k` is the spark that was at `order[k]`.
    ///
    /// Used to sort sparks by grid cell (for example by
    /// [`NeighbourGrid::sorted_indices`](crate::NeighbourGrid::sorted_indices)) so that
    /// neighbouring sparks are neighbours in memory. O(n); allocation-free once `scratch`
    /// has held a set this large. Column capacities are unchanged.
    ///
    /// # Panics
    ///
    /// When `order` is not a permutation of `0..self.len()` (checked before any column is
    /// touched, so a panic leaves the set as it was).
    pub fn reorder(&mut self, order: &[u32], scratch: &mut ReorderScratch<D>) {
        let n = self.len();
        assert_eq!(order.len(), n, "reorder: order length must equal the spark count");
        let seen = &mut scratch.seen;
        seen.clear();
        seen.resize(n, false);
        for &k in order {
            let k = k as usize;
            assert!(k < n && !seen[k], "reorder: order is not a permutation of 0..len");
            seen[k] = true;
        }
        gather(&mut self.id, order, &mut scratch.u64s);
        gather(&mut self.position, order, &mut scratch.vectors);
        gather(&mut self.velocity, order, &mut scratch.vectors);
        gather(&mut self.radius, order, &mut scratch.reals);
        gather(&mut self.temperature, order, &mut scratch.reals);
        gather(&mut self.eta, order, &mut scratch.reals);
        gather(&mut self.age, order, &mut scratch.reals);
        gather(&mut self.kind, order, &mut scratch.kinds);
        for c in &mut self.extra {
            gather(&mut c.data, order, &mut scratch.reals);
        }
    }
}

/// Reusable buffers for [`SparkSet::reorder`], so that sorting every step allocates
/// nothing once warm.
#[derive(Debug, Clone)]
pub struct ReorderScratch<D: Dim = D2> {
    u64s: Vec<u64>,
    vectors: Vec<D>,
    reals: Vec<Real>,
    kinds: Vec<SparkKind>,
    seen: Vec<bool>,
}

impl<D: Dim> Default for ReorderScratch<D> {
    fn default() -> Self {
        Self { u64s: Vec::new(), vectors: Vec::new(), reals: Vec::new(), kinds: Vec::new(), seen: Vec::new() }
    }
}

impl<D: Dim> ReorderScratch<D> {
    /// Empty scratch; it grows to the largest set reordered with it.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }
}

/// Stable in-place compaction of one column, branch-free: every element is copied down to
/// the next free slot, which advances only past kept ones.
/// Keeps `col[first + k]` where `keep[k]` (everything before `first` stays), in order.
fn compact<T: Copy>(col: &mut Vec<T>, first: usize, keep: &[bool]) {
    let mut w = first;
    for r in first..col.len() {
        let v = col[r];
        col[w] = v;
        w += usize::from(keep[r - first]);
    }
    col.truncate(w);
}

/// `col[k] = old col[order[k]]`, through `buf`, copying back so `col` keeps its buffer.
fn gather<T: Copy>(col: &mut [T], order: &[u32], buf: &mut Vec<T>) {
    buf.clear();
    buf.extend(order.iter().map(|&k| col[k as usize]));
    col.copy_from_slice(buf);
}

#[cfg(test)]
mod tests {
    use super::*;
    use ff_grid::Vector;

    fn spark(id: u64) -> NewSpark {
        let f = id as Real;
        NewSpark {
            id,
            position: Vector::new(f, -f),
            velocity: Vector::new(2.0 * f, 1.0),
            radius: f * 0.5,
            eta: f + 0.25,
        }
    }

    fn set(n: u64) -> SparkSet {
        let mut s = SparkSet::new();
        for id in 0..n {
            s.push(spark(id));
        }
        let c = s.columns_mut();
        for (i, (t, (a, k))) in
            c.temperature.iter_mut().zip(c.age.iter_mut().zip(c.kind.iter_mut())).enumerate()
        {
            *t = i as Real * 0.01;
            *a = i as Real * 3.0;
            *k = if i.is_multiple_of(3) { SparkKind::Dispersed } else { SparkKind::NearFlame };
        }
        s
    }

    /// Every column of spark `i` is a function of its id: checks alignment.
    fn assert_aligned(s: &SparkSet) {
        for i in 0..s.len() {
            let id = s.ids()[i];
            let f = id as Real;
            let orig = id as usize;
            assert_eq!(s.positions()[i], Vector::new(f, -f));
            assert_eq!(s.velocities()[i], Vector::new(2.0 * f, 1.0));
            assert_eq!(s.radii()[i], f * 0.5);
            assert_eq!(s.etas()[i], f + 0.25);
            assert_eq!(s.temperatures()[i], orig as Real * 0.01);
            assert_eq!(s.ages()[i], orig as Real * 3.0);
            let kind = if orig.is_multiple_of(3) { SparkKind::Dispersed } else { SparkKind::NearFlame };
            assert_eq!(s.kinds()[i], kind);
        }
    }

    #[test]
    fn bytes_per_spark_is_the_column_sum() {
        assert_eq!(SparkSet::<ff_grid::D2>::BYTES_PER_SPARK, 41);
        assert_eq!(SparkSet::<ff_grid::D3>::BYTES_PER_SPARK, 49);
        assert_eq!(size_of::<SparkKind>(), 1);
    }

    #[test]
    fn push_sets_defaults() {
        let mut s = SparkSet::with_capacity(4);
        assert!(s.is_empty());
        s.push(spark(7));
        assert_eq!(s.len(), 1);
        assert_eq!(s.temperatures(), &[0.0]);
        assert_eq!(s.ages(), &[0.0]);
        assert_eq!(s.kinds(), &[SparkKind::NearFlame]);
        assert_eq!(s.columns_mut().ids, &[7]);
        s.clear();
        assert!(s.is_empty());
    }

    #[test]
    fn retain_mask_is_stable_and_aligned() {
        let mut s = set(50);
        let keep: Vec<bool> = (0..50).map(|i| i % 4 != 1 && i != 49).collect();
        let removed = s.retain_mask(&keep);
        assert_eq!(removed, keep.iter().filter(|k| !**k).count());
        let expect: Vec<u64> = (0..50).filter(|&i| keep[i as usize]).collect();
        assert_eq!(s.ids(), &expect[..]);
        assert_aligned(&s);
    }

    /// Large enough for the parallel path: the same columns as filtering each one, at one
    /// and two threads.
    #[test]
    fn retain_mask_in_parallel_matches_filtering() {
        let n = 3 * ff_grid::par::CHUNK + 17;
        let keep: Vec<bool> = (0..n).map(|i| (i * 7919) % 13 > 3 && i != 5).collect();
        let expect: Vec<u64> = (0..n as u64).filter(|&i| keep[i as usize]).collect();
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut s = set(n as u64);
            let removed = pool.install(|| s.retain_mask(&keep));
            assert_eq!(removed, n - expect.len());
            assert_eq!(s.ids(), &expect[..], "{threads} threads");
            assert_aligned(&s);
        }
        // Nothing removed: nothing moves.
        let mut s = set(100);
        assert_eq!(s.retain_mask(&[true; 100]), 0);
        assert_eq!(s.len(), 100);
        assert_aligned(&s);
    }

    #[test]
    fn retain_mask_does_not_reallocate() {
        let mut s = set(100);
        let p = s.positions().as_ptr();
        let keep = vec![false; 100];
        assert_eq!(s.retain_mask(&keep), 100);
        assert!(s.is_empty());
        assert_eq!(s.positions().as_ptr(), p);
    }

    #[test]
    fn reorder_keeps_columns_aligned() {
        let mut s = set(37);
        let order: Vec<u32> = (0..37u32).map(|k| (k * 11) % 37).collect();
        let mut scratch = ReorderScratch::<ff_grid::D2>::new();
        s.reorder(&order, &mut scratch);
        let ids: Vec<u64> = order.iter().map(|&k| u64::from(k)).collect();
        assert_eq!(s.ids(), &ids[..]);
        assert_aligned(&s);
        // A warm scratch does not grow.
        let caps = (scratch.reals.capacity(), scratch.vectors.capacity());
        let pos = s.positions().as_ptr();
        s.reorder(&order, &mut scratch);
        assert_eq!(caps, (scratch.reals.capacity(), scratch.vectors.capacity()));
        assert_eq!(pos, s.positions().as_ptr());
        assert_aligned(&s);
    }

    /// Named columns travel with their sparks through pushes, removals (sequential and
    /// parallel) and reordering: the value stays the one written for that spark's id.
    #[test]
    fn named_columns_stay_with_their_sparks() {
        let n = 3 * ff_grid::par::CHUNK + 17;
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut s = set(n as u64 / 2);
            s.add_column("charge", -1.0);
            s.add_column("charge", 5.0); // a second declaration keeps the first
            for id in n as u64 / 2..n as u64 {
                s.push(spark(id));
            }
            assert_eq!(s.column_initial("charge"), Some(-1.0));
            assert!(s.column("charge").unwrap().iter().all(|&c| c == -1.0));
            let ids = s.ids().to_vec();
            for (c, id) in s.column_mut("charge").unwrap().iter_mut().zip(ids) {
                *c = id as Real * 0.5;
            }
            let keep: Vec<bool> = (0..n).map(|i| (i * 7919) % 13 > 3).collect();
            pool.install(|| s.retain_mask(&keep));
            let order: Vec<u32> = (0..s.len() as u32).rev().collect();
            s.reorder(&order, &mut ReorderScratch::new());
            s.push(spark(n as u64));
            let charge = s.column("charge").unwrap();
            assert_eq!(charge.len(), s.len());
            for (i, &id) in s.ids().iter().enumerate() {
                let expect = if id == n as u64 { -1.0 } else { id as Real * 0.5 };
                assert_eq!(charge[i], expect, "spark {id}, {threads} threads");
                assert_eq!(s.positions()[i], Vector::new(id as Real, -(id as Real)));
            }
            assert_eq!(s.bytes_per_spark(), SparkSet::<Vector>::BYTES_PER_SPARK + 4);
        }
    }

    #[test]
    #[should_panic(expected = "not a permutation")]
    fn reorder_rejects_duplicates() {
        let mut s = set(3);
        s.reorder(&[0, 0, 2], &mut ReorderScratch::new());
    }
}
