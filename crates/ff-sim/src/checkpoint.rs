//! Checkpoints: the whole state of a [`Simulation`] as bytes, and back.
//!
//! A checkpoint holds everything a step reads that an earlier step wrote: the flame's
//! velocity, temperature, last pressure (the next solve's starting guess), time and step
//! count; the emitter's energy memory and id counter; every column of every live spark;
//! the step counter, the run's totals and its metric sums. Everything else a step touches
//! is scratch rebuilt from these, and every random draw is keyed by (seed, spark id,
//! step), so a simulation restored from a checkpoint continues bit for bit as the one
//! that wrote it.
//!
//! The sparks' named columns (the per-spark state forces declare, such as
//! `ember_temperature`) are saved with the built-in ones.
//!
//! Not included: the scene itself (the caller builds the simulation from the same scene,
//! and [`Simulation::restore_checkpoint`] refuses a checkpoint of another scene by its
//! fingerprint), and any state a user force keeps in its own fields rather than in
//! declared columns.
//!
//! Format, little-endian throughout: the magic `FFSIMCK\0`, a `u32` format version, the
//! payload length (`u64`), the payload, and an FNV-1a 64 checksum of the payload. Floats
//! are stored as their bits, so nothing is rounded on the way.

use ff_forces::{NewSpark, SparkKind, SparkSet};
use ff_grid::{Dim, Field, Lattice, MacGrid, Real};

use crate::sim::{Removed, Simulation};

const MAGIC: &[u8; 8] = b"FFSIMCK\0";
/// The checkpoint format this build writes and reads. Format 2 added the Fig. 3 cool
/// spread to the run metrics' words, the sparks' named columns, and fingerprints the
/// serialised scene.
pub const CHECKPOINT_FORMAT: u32 = 2;

/// Why a checkpoint could not be restored. The simulation is unchanged after any of these.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CheckpointError {
    /// The bytes do not start with the checkpoint magic.
    #[error("not a fireflake simulation checkpoint")]
    NotACheckpoint,
    /// Written by another version, in another format.
    #[error("made by another version (checkpoint format {found}; this build reads format {supported})")]
    Format {
        /// The version in the file.
        found: u32,
        /// The version this build reads.
        supported: u32,
    },
    /// Truncated, or its checksum does not match.
    #[error("checkpoint is damaged: {0}")]
    Damaged(String),
    /// Written by a simulation of a different scene (or different settings).
    #[error("checkpoint belongs to another scene (fingerprint {found:#018x}, this scene {expected:#018x})")]
    SceneMismatch {
        /// The fingerprint in the checkpoint.
        found: u64,
        /// This simulation's scene fingerprint.
        expected: u64,
    },
}

/// FNV-1a, 64 bits: the checksum of checkpoints and the hash behind scene fingerprints.
#[must_use]
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

struct Writer(Vec<u8>);

impl Writer {
    fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.u64(v.to_bits());
    }
    fn f32s(&mut self, v: &[Real]) {
        self.u64(v.len() as u64);
        self.0.reserve(v.len() * 4);
        for x in v {
            self.0.extend_from_slice(&x.to_bits().to_le_bytes());
        }
    }
    fn f64s(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        self.0.reserve(v.len() * 8);
        for x in v {
            self.f64(*x);
        }
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], CheckpointError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len()).ok_or_else(|| {
            CheckpointError::Damaged(format!(
                "ends inside {what} (at byte {} of {})",
                self.at,
                self.bytes.len()
            ))
        })?;
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u8(&mut self, what: &str) -> Result<u8, CheckpointError> {
        Ok(self.take(1, what)?[0])
    }
    fn u64(&mut self, what: &str) -> Result<u64, CheckpointError> {
        let b = self.take(8, what)?;
        Ok(u64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
    }
    fn f64(&mut self, what: &str) -> Result<f64, CheckpointError> {
        Ok(f64::from_bits(self.u64(what)?))
    }
    /// A length-prefixed array of `size`-byte items, checked against what is left.
    fn len(&mut self, size: usize, what: &str) -> Result<usize, CheckpointError> {
        let n = self.u64(what)?;
        let left = (self.bytes.len() - self.at) as u64;
        if n.checked_mul(size as u64).is_none_or(|b| b > left) {
            return Err(CheckpointError::Damaged(format!(
                "{what} claims {n} values, more than the file holds"
            )));
        }
        Ok(n as usize)
    }
    fn f32s(&mut self, what: &str) -> Result<Vec<Real>, CheckpointError> {
        let n = self.len(4, what)?;
        let b = self.take(n * 4, what)?;
        Ok(b.chunks_exact(4).map(|c| Real::from_bits(u32::from_le_bytes([c[0], c[1], c[2], c[3]]))).collect())
    }
    fn f64s(&mut self, what: &str) -> Result<Vec<f64>, CheckpointError> {
        let n = self.len(8, what)?;
        (0..n).map(|_| self.f64(what)).collect()
    }
    fn vectors<D: Dim>(&mut self, what: &str) -> Result<Vec<D>, CheckpointError> {
        let flat = self.f32s(what)?;
        if flat.len() % D::DIM != 0 {
            return Err(CheckpointError::Damaged(format!(
                "{what} has {} components, not a multiple of {}",
                flat.len(),
                D::DIM
            )));
        }
        Ok(flat.chunks_exact(D::DIM).map(|c| D::from_fn(|a| c[a])).collect())
    }
}

fn damaged(what: impl std::fmt::Display) -> CheckpointError {
    CheckpointError::Damaged(what.to_string())
}

impl<D: Dim> Simulation<D> {
    /// The fingerprint of the scene this simulation runs ([`Scene::fingerprint`](crate::Scene::fingerprint)).
    #[must_use]
    pub fn scene_fingerprint(&self) -> u64 {
        self.scene().fingerprint()
    }

    /// The whole state of the simulation as bytes (see the [module docs](crate::checkpoint)
    /// for what it holds). A few bytes per grid cell and 41 per live spark (49 in 3D).
    #[must_use]
    pub fn checkpoint(&self) -> Vec<u8> {
        let fluid = self.fluid();
        let sparks = self.sparks();
        let cells = fluid.shape().n_cells();
        let mut w = Writer(Vec::with_capacity(64 + cells * 28 + sparks.len() * 48));
        w.u64(self.scene_fingerprint());
        // The simulation's own counters.
        w.u64(self.steps());
        w.u64(self.emitted_total());
        let r = self.removed_total();
        for c in [r.left_domain, r.too_old, r.cooled, r.non_finite] {
            w.u64(c);
        }
        let m = self.run_metrics().to_words();
        w.u64(m.len() as u64);
        for x in m {
            w.u64(x);
        }
        // The flame.
        w.f64(fluid.time());
        w.u64(fluid.steps());
        w.f32s(fluid.velocity().u.as_slice());
        w.f32s(fluid.velocity().v.as_slice());
        if fluid.shape().is_3d() {
            w.f32s(fluid.velocity().w.as_slice());
        }
        w.f32s(fluid.temperature().as_slice());
        w.f64s(fluid.pressure());
        // The emitter.
        w.u64(self.emitter().next_id());
        match self.emitter().previous_energy() {
            Some(e) => {
                w.u8(1);
                w.f32s(e.as_slice());
            }
            None => w.u8(0),
        }
        // The sparks, column by column.
        w.u64(sparks.len() as u64);
        for &id in sparks.ids() {
            w.u64(id);
        }
        let flat = |v: &[D]| v.iter().flat_map(|p| (0..D::DIM).map(|a| p.axis(a))).collect::<Vec<Real>>();
        w.f32s(&flat(sparks.positions()));
        w.f32s(&flat(sparks.velocities()));
        w.f32s(sparks.radii());
        w.f32s(sparks.temperatures());
        w.f32s(sparks.etas());
        w.f32s(sparks.ages());
        for &k in sparks.kinds() {
            w.u8(k as u8);
        }
        // The named columns forces own: count, then each name, its initial value, values.
        w.u64(sparks.column_names().count() as u64);
        for (name, values) in sparks.named_columns() {
            w.u64(name.len() as u64);
            for &b in name.as_bytes() {
                w.u8(b);
            }
            w.f32s(&[sparks.column_initial(name).unwrap_or(Real::NAN)]);
            w.f32s(values);
        }
        let payload = w.0;
        let mut out = Vec::with_capacity(payload.len() + 28);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&CHECKPOINT_FORMAT.to_le_bytes());
        out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        out.extend_from_slice(&payload);
        out.extend_from_slice(&fnv1a(&payload).to_le_bytes());
        out
    }

    /// Restores a state written by [`Simulation::checkpoint`] of a simulation of the same
    /// scene. Everything is checked before anything changes: on an error the simulation
    /// is as it was.
    pub fn restore_checkpoint(&mut self, bytes: &[u8]) -> Result<(), CheckpointError> {
        self.restore(bytes, true)
    }

    /// Restores a state written by [`Simulation::checkpoint`] of a simulation of another
    /// scene on the same grid, which then goes on from it under this simulation's own
    /// scene: another method, chaos term, emission thresholds or inlets, from the same
    /// flame and sparks (an interactive viewer changing them mid-run). Everything but the
    /// scene fingerprint is checked as [`Simulation::restore_checkpoint`] checks it; a
    /// checkpoint of another grid is refused as damaged. On an error the simulation is as
    /// it was.
    ///
    /// ```
    /// use ff_sim::{Method, Scene, Simulation};
    ///
    /// let mut scene = Scene::default();
    /// (scene.fluid.nx, scene.fluid.ny) = (24, 24);
    /// let mut paper = Simulation::new(scene.clone())?;
    /// for _ in 0..4 {
    ///     paper.step()?;
    /// }
    /// let mut kim = Simulation::new(Scene { method: Method::Kim2017, ..scene })?;
    /// assert!(kim.restore_checkpoint(&paper.checkpoint()).is_err(), "another scene");
    /// kim.adopt_checkpoint(&paper.checkpoint())?;
    /// assert_eq!((kim.steps(), kim.sparks().ids()), (4, paper.sparks().ids()));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn adopt_checkpoint(&mut self, bytes: &[u8]) -> Result<(), CheckpointError> {
        self.restore(bytes, false)
    }

    fn restore(&mut self, bytes: &[u8], same_scene: bool) -> Result<(), CheckpointError> {
        if bytes.len() < 12 || &bytes[..8] != MAGIC {
            return Err(CheckpointError::NotACheckpoint);
        }
        let found = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
        if found != CHECKPOINT_FORMAT {
            return Err(CheckpointError::Format { found, supported: CHECKPOINT_FORMAT });
        }
        let mut head = Reader { bytes, at: 12 };
        let len = head.u64("the header")?;
        let payload_end = usize::try_from(len)
            .ok()
            .and_then(|l| l.checked_add(20))
            .filter(|&e| e.checked_add(8).is_some_and(|t| t <= bytes.len()))
            .ok_or_else(|| damaged(format!("truncated: {} bytes, the header promises more", bytes.len())))?;
        let payload = &bytes[20..payload_end];
        let sum = u64::from_le_bytes(bytes[payload_end..payload_end + 8].try_into().unwrap_or([0; 8]));
        if sum != fnv1a(payload) || payload_end + 8 != bytes.len() {
            return Err(damaged("checksum mismatch"));
        }
        let mut r = Reader { bytes: payload, at: 0 };
        let fingerprint = r.u64("the scene fingerprint")?;
        if same_scene && fingerprint != self.scene_fingerprint() {
            return Err(CheckpointError::SceneMismatch {
                found: fingerprint,
                expected: self.scene_fingerprint(),
            });
        }
        let step = r.u64("the step")?;
        let emitted = r.u64("the emitted count")?;
        let removed = Removed {
            left_domain: r.u64("the removal counts")?,
            too_old: r.u64("the removal counts")?,
            cooled: r.u64("the removal counts")?,
            non_finite: r.u64("the removal counts")?,
        };
        let n_words = r.len(8, "the run metrics")?;
        let words: Vec<u64> = (0..n_words).map(|_| r.u64("the run metrics")).collect::<Result<_, _>>()?;
        let metrics = crate::RunMetrics::from_words(&words).ok_or_else(|| damaged("run metrics"))?;

        let shape = *self.fluid().shape();
        let time = r.f64("the flame time")?;
        let fluid_steps = r.u64("the flame steps")?;
        let u = Field::from_vec(shape, Lattice::FaceX, r.f32s("velocity u")?).map_err(damaged)?;
        let v = Field::from_vec(shape, Lattice::FaceY, r.f32s("velocity v")?).map_err(damaged)?;
        let w = if shape.is_3d() {
            Field::from_vec(shape, Lattice::FaceZ, r.f32s("velocity w")?).map_err(damaged)?
        } else {
            Field::zeros(shape, Lattice::FaceZ)
        };
        let temperature = Field::from_vec(shape, Lattice::Centre, r.f32s("temperature")?).map_err(damaged)?;
        let pressure = r.f64s("pressure")?;
        if pressure.len() != self.fluid().pressure().len() {
            return Err(damaged(format!(
                "pressure has {} values, this grid {}",
                pressure.len(),
                self.fluid().pressure().len()
            )));
        }
        let next_id = r.u64("the next spark id")?;
        let energy = match r.u8("the energy flag")? {
            0 => None,
            1 => Some(Field::from_vec(shape, Lattice::Centre, r.f32s("the energy field")?).map_err(damaged)?),
            f => return Err(damaged(format!("energy flag {f}"))),
        };
        let n = r.len(8, "the spark ids")?;
        let ids: Vec<u64> = (0..n).map(|_| r.u64("the spark ids")).collect::<Result<_, _>>()?;
        let positions = r.vectors::<D>("spark positions")?;
        let velocities = r.vectors::<D>("spark velocities")?;
        let radii = r.f32s("spark radii")?;
        let temps = r.f32s("spark temperatures")?;
        let etas = r.f32s("spark lifetimes")?;
        let ages = r.f32s("spark ages")?;
        let kinds: Vec<SparkKind> = r
            .take(n, "spark kinds")?
            .iter()
            .map(|&k| match k {
                0 => Ok(SparkKind::NearFlame),
                1 => Ok(SparkKind::Dispersed),
                k => Err(damaged(format!("spark kind {k}"))),
            })
            .collect::<Result<_, _>>()?;
        let n_columns = r.len(9, "the named spark columns")?;
        let mut columns = Vec::with_capacity(n_columns);
        for _ in 0..n_columns {
            let len = r.len(1, "a spark column name")?;
            let name = std::str::from_utf8(r.take(len, "a spark column name")?)
                .map_err(|_| damaged("a spark column name is not UTF-8"))?
                .to_owned();
            let initial = match r.f32s("a spark column's initial value")?[..] {
                [x] => x,
                _ => return Err(damaged(format!("column `{name}` has no initial value"))),
            };
            let values = r.f32s("a spark column")?;
            if values.len() != n {
                return Err(damaged(format!("{n} spark ids but {} values in column `{name}`", values.len())));
            }
            columns.push((name, initial, values));
        }
        if r.at != payload.len() {
            return Err(damaged(format!("{} unread bytes at the end", payload.len() - r.at)));
        }
        for (what, len) in [
            ("positions", positions.len()),
            ("velocities", velocities.len()),
            ("radii", radii.len()),
            ("temperatures", temps.len()),
            ("lifetimes", etas.len()),
            ("ages", ages.len()),
        ] {
            if len != n {
                return Err(damaged(format!("{n} spark ids but {len} {what}")));
            }
        }
        if ids.iter().any(|&id| id >= next_id) {
            return Err(damaged("a spark id is not below the next id"));
        }
        let mut sparks = SparkSet::with_capacity(n);
        for k in 0..n {
            sparks.push(NewSpark {
                id: ids[k],
                position: positions[k],
                velocity: velocities[k],
                radius: radii[k],
                eta: etas[k],
            });
        }
        {
            let cols = sparks.columns_mut();
            cols.temperature.copy_from_slice(&temps);
            cols.age.copy_from_slice(&ages);
            cols.kind.copy_from_slice(&kinds);
        }
        for (name, initial, values) in columns {
            sparks.set_column(&name, initial, values);
        }
        let mut velocity = MacGrid::zeros(shape);
        velocity.u = u;
        velocity.v = v;
        velocity.w = w;
        // Every check is done; the fallible restores below check lengths this function
        // has already checked, so the state cannot be left half-restored.
        self.restore_parts(velocity, temperature, pressure, time, fluid_steps, energy, next_id)
            .map_err(damaged)?;
        self.restore_counters(step, emitted, removed, metrics, sparks);
        Ok(())
    }
}
