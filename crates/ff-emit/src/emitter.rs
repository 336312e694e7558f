//! The emitter: energy per cell, the candidate test of eq. 9, and the bounded spawn.

use ff_grid::{D2, Dim, Field, GridShape, Lattice, MacGrid, Problem, Real, StepContext};

use crate::config::EmitterConfig;
use crate::rng;

/// Errors raised when building or restoring an [`Emitter`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EmitError {
    /// The configuration failed [`EmitterConfig::validate`]; every problem is listed.
    #[error("invalid emitter configuration: {}", ff_grid::problem::join(.0))]
    InvalidConfig(Vec<Problem>),
    /// A restored energy field does not belong to the emitter's grid, or is not on the
    /// cell centres.
    #[error(
        "energy field is a {got_lattice:?} field of {got_nx} x {got_ny} cells, \
         the emitter needs a Centre field of {nx} x {ny} cells"
    )]
    FieldMismatch {
        /// Cells along x of the emitter's grid.
        nx: usize,
        /// Cells along y of the emitter's grid.
        ny: usize,
        /// Cells along x of the given field's grid.
        got_nx: usize,
        /// Cells along y of the given field's grid.
        got_ny: usize,
        /// The given field's lattice.
        got_lattice: Lattice,
    },
}

/// A spark to be born: what the emitter decides, for the spark store to take over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spawn<D: Dim = D2> {
    /// Unique id, never reused, increasing in the order spawns are made.
    pub id: u64,
    /// Position in domain units, inside the domain and inside the candidate cell.
    pub position: D,
    /// Initial velocity: the gas velocity at `position` plus a random part of magnitude
    /// at most [`EmitterConfig::velocity_jitter`], in domain units per second.
    pub velocity: D,
    /// Radius in domain units, uniform on
    /// `[radius_min, radius_max]` of [`EmitterConfig`].
    pub radius: Real,
    /// Initial lifetime `eta` of eq. 11 ([`EmitterConfig::eta_init`]).
    pub eta: Real,
}

/// What one call to [`Emitter::emit`] did.
///
/// `accepted = emitted + dropped_budget + dropped_cap`. The budget is applied before
/// the cap: `dropped_budget` counts the accepted cells beyond `budget_per_step`, and
/// `dropped_cap` those the budget allowed but the live-spark cap (or, in theory, the id
/// space) did not.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct EmitStats {
    /// Cells that met the criterion of eq. 9 (`dE/dt > k_e` and `E_t > k_t`).
    pub candidates: usize,
    /// Candidates that passed the per-cell spawn probability.
    pub accepted: usize,
    /// Spawns appended to the output.
    pub emitted: usize,
    /// Accepted cells dropped because the step's budget was spent.
    pub dropped_budget: usize,
    /// Accepted cells dropped because the live-spark cap was reached.
    pub dropped_cap: usize,
}

/// Decides where and when sparks are born, from the energy criterion of eqs. 8-9 of
/// Kim 2023, bounded by a probability, a per-step budget and a live cap.
///
/// It keeps the energy field of the previous call (for the finite difference `dE/dt`),
/// the next spark id, and scratch buffers that are reused from step to step: once the
/// candidate list has grown to the largest front seen, a step allocates nothing (beyond
/// what the caller's `out` needs).
#[derive(Debug, Clone)]
pub struct Emitter {
    shape: GridShape,
    config: EmitterConfig,
    /// `E` of the current call, written by [`Emitter::emit`] then swapped into `prev`.
    energy: Field,
    /// `E` of the previous call; meaningful only when `prev_valid`.
    prev: Field,
    prev_valid: bool,
    next_id: u64,
    /// Indices (`j * nx + i`) of the accepted candidate cells of the current call.
    accepted: Vec<u32>,
}

impl Emitter {
    /// An emitter for grid `shape`, with no energy memory and ids starting at 0.
    ///
    /// Fails with [`EmitError::InvalidConfig`] listing every problem of `config`.
    pub fn new(shape: GridShape, config: EmitterConfig) -> Result<Self, EmitError> {
        config.validate().map_err(EmitError::InvalidConfig)?;
        Ok(Self {
            shape,
            config,
            energy: Field::zeros(shape, Lattice::Centre),
            prev: Field::zeros(shape, Lattice::Centre),
            prev_valid: false,
            next_id: 0,
            accepted: Vec::new(),
        })
    }

    /// The grid this emitter works on.
    #[must_use]
    pub fn shape(&self) -> &GridShape {
        &self.shape
    }

    /// The configuration in use.
    #[must_use]
    pub fn config(&self) -> &EmitterConfig {
        &self.config
    }

    /// Replaces the configuration (e.g. to tune a live scene), keeping the energy
    /// memory and the id counter. On error the old configuration stays.
    pub fn set_config(&mut self, config: EmitterConfig) -> Result<(), EmitError> {
        config.validate().map_err(EmitError::InvalidConfig)?;
        self.config = config;
        Ok(())
    }

    /// The id the next spawn (or [`Emitter::allocate_id`]) will get.
    #[must_use]
    pub fn next_id(&self) -> u64 {
        self.next_id
    }

    /// Takes the next id for a spark placed by hand (a traced spark, a test), so that it
    /// can never collide with an emitted one.
    ///
    /// # Panics
    ///
    /// When all `2^64 - 1` ids have been handed out (not reachable in practice; ids are
    /// never reused, so there is no wrapping around).
    pub fn allocate_id(&mut self) -> u64 {
        let id = self.next_id;
        self.next_id = id.checked_add(1).expect("spark id space exhausted");
        id
    }

    /// The energy field `E = c_t T + 1/2 rho |u|^2` of the last call to
    /// [`Emitter::emit`], on the cell centres, or `None` before the first call and after
    /// [`Emitter::reset_memory`]. With [`Emitter::next_id`] it is the whole state a
    /// checkpoint needs.
    #[must_use]
    pub fn previous_energy(&self) -> Option<&Field> {
        self.prev_valid.then_some(&self.prev)
    }

    /// Restores the state saved from [`Emitter::previous_energy`] and
    /// [`Emitter::next_id`]. `None` means "no memory": the next call only records.
    ///
    /// Fails with [`EmitError::FieldMismatch`], leaving the emitter unchanged, when the
    /// field is not a cell-centre field of this grid.
    pub fn restore_state(&mut self, previous_energy: Option<Field>, next_id: u64) -> Result<(), EmitError> {
        match previous_energy {
            Some(field) => {
                if field.lattice() != Lattice::Centre || *field.shape() != self.shape {
                    return Err(EmitError::FieldMismatch {
                        nx: self.shape.nx(),
                        ny: self.shape.ny(),
                        got_nx: field.shape().nx(),
                        got_ny: field.shape().ny(),
                        got_lattice: field.lattice(),
                    });
                }
                self.prev = field;
                self.prev_valid = true;
            }
            None => self.prev_valid = false,
        }
        self.next_id = next_id;
        Ok(())
    }

    /// Forgets the previous energy field (after a scene reset or a teleport of the
    /// flame): the next call records `E` and emits nothing. The id counter is kept.
    pub fn reset_memory(&mut self) {
        self.prev_valid = false;
    }

    /// One emission step: appends this step's new sparks to `out` (which the caller
    /// clears) and says what happened.
    ///
    /// Per cell, eq. 8: `E = c_t T + 1/2 rho |u|^2`, with `u` at the cell centre the
    /// mean of the two faces on each axis. Eq. 9: the cell is a candidate where
    /// `(E - E_prev) / dt > k_e` and `c_t T > k_t`, `E_prev` being the energy of the
    /// previous call (a backward finite difference over the last step). A cell whose
    /// energy, now or at the previous call, is not finite (a NaN or infinite temperature
    /// or velocity) is never a candidate.
    ///
    /// Each candidate is accepted with [`EmitterConfig::probability`]. At most
    /// `min(budget_per_step, max_live - n_live)` accepted cells spawn (none when
    /// `n_live >= max_live`); when more are accepted, a uniformly random subset of that
    /// size is kept (partial Fisher-Yates), so no region of the grid is favoured. Each
    /// kept cell spawns one spark, in row-major cell order (bottom row first): position
    /// jittered about the cell centre by [`EmitterConfig::position_jitter`] cells and
    /// kept inside the domain; velocity `velocity.sample(position)` plus a random part
    /// uniform on the disc of radius [`EmitterConfig::velocity_jitter`]; radius uniform
    /// on `[radius_min, radius_max]`; `eta = eta_init`; the next id.
    ///
    /// `ctx` gives the time step `dt` of the difference, and the seed and step index
    /// that key the step's random stream.
    ///
    /// The first call (and the first after [`Emitter::reset_memory`]) has no previous
    /// field: it records `E` and emits nothing. So does a call with `dt <= 0` or a
    /// non-finite `dt`: it emits nothing and reports no candidates, but still records
    /// `E`, so the next call differences against the latest fields.
    ///
    /// Deterministic: all randomness comes from one Xoshiro256++ stream keyed by a
    /// SplitMix64 mix of `(seed, step)` and drawn in a fixed order (acceptance per
    /// candidate in row-major order, then the subset, then each spawn's draws), so the
    /// same inputs give the same spawns on every machine and thread count.
    ///
    /// # Panics
    ///
    /// When `velocity` is not on this emitter's grid, or `temperature` is not a
    /// cell-centre field of it (a wiring error, not a run-time condition).
    ///
    /// # Examples
    ///
    /// A whole grid heating up makes every cell a candidate; the budget and the live cap
    /// bound what is born:
    ///
    /// ```
    /// use ff_emit::{Emitter, EmitterConfig, Field, GridShape, Lattice, MacGrid, StepContext};
    ///
    /// let shape = GridShape::new(32, 32)?;
    /// let config = EmitterConfig { probability: 1.0, budget_per_step: 10, ..EmitterConfig::default() };
    /// let mut emitter = Emitter::new(shape, config)?;
    /// let still = MacGrid::zeros(shape);
    /// let hot = |t: f32| Field::filled(shape, Lattice::Centre, t);
    /// let ctx = StepContext::new(shape, 0.1, 7); // grid, dt, seed
    /// let mut out: Vec<ff_emit::Spawn> = Vec::new();
    ///
    /// // The first call only records the energy.
    /// assert_eq!(emitter.emit(&ctx.at(0), &still, &hot(3.0), 0, &mut out).emitted, 0);
    ///
    /// // T from 3 to 4: dE/dt = 10 > k_e and E_t = 4 > k_t in all 1024 cells.
    /// let stats = emitter.emit(&ctx.at(1), &still, &hot(4.0), 0, &mut out);
    /// assert_eq!((stats.candidates, stats.accepted), (1024, 1024));
    /// assert_eq!((stats.emitted, stats.dropped_budget), (10, 1014));
    /// assert_eq!(out.iter().map(|s| s.id).collect::<Vec<_>>(), (0..10).collect::<Vec<_>>());
    ///
    /// // Three sparks short of the live cap, only three are born.
    /// out.clear();
    /// let stats = emitter.emit(&ctx.at(2), &still, &hot(5.0), config.max_live - 3, &mut out);
    /// assert_eq!((stats.emitted, stats.dropped_cap), (3, 7));
    /// assert_eq!(emitter.next_id(), 13);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn emit<D: Dim>(
        &mut self,
        ctx: &StepContext,
        velocity: &MacGrid,
        temperature: &Field,
        n_live: usize,
        out: &mut Vec<Spawn<D>>,
    ) -> EmitStats {
        assert!(D::matches(&self.shape), "emit: {} spawns asked of a {}D grid", D::NAME, self.shape.dim());
        debug_assert_eq!(ctx.shape, self.shape, "emit: the step's grid is not the emitter's");
        let (dt, step, seed) = (ctx.dt, ctx.index, ctx.seed);
        assert!(
            *velocity.shape() == self.shape,
            "emit: velocity grid {}x{} differs from the emitter's {}x{}",
            velocity.shape().nx(),
            velocity.shape().ny(),
            self.shape.nx(),
            self.shape.ny()
        );
        assert!(
            temperature.lattice() == Lattice::Centre && *temperature.shape() == self.shape,
            "emit: temperature must be a Centre field of the emitter's {}x{} grid",
            self.shape.nx(),
            self.shape.ny()
        );

        self.compute_energy(velocity, temperature);
        let have_prev = self.prev_valid;
        std::mem::swap(&mut self.energy, &mut self.prev);
        self.prev_valid = true;
        // Now `self.prev` holds this call's E and `self.energy` the previous call's.

        let mut stats = EmitStats::default();
        let dt_ok = dt.is_finite() && dt > 0.0;
        if !(have_prev && dt_ok) {
            return stats;
        }

        let cfg = self.config;
        let mut rng = rng::step_rng(seed, step);

        // Candidates (eq. 9), thinned by the spawn probability, in row-major order.
        self.accepted.clear();
        let e_now = self.prev.as_slice();
        let e_old = self.energy.as_slice();
        let t = temperature.as_slice();
        for (idx, ((&e, &ep), &temp)) in e_now.iter().zip(e_old).zip(t).enumerate() {
            if !(e.is_finite() && ep.is_finite()) {
                continue;
            }
            let e_t = cfg.c_t * temp;
            let rate = (e - ep) / dt;
            if rate > cfg.k_e && e_t > cfg.k_t {
                stats.candidates += 1;
                if rng::unit(&mut rng) < cfg.probability {
                    // `GridShape` holds at most `MAX_CELLS` cells: the index fits (see
                    // the assertion below).
                    self.accepted.push(idx as u32);
                }
            }
        }
        stats.accepted = self.accepted.len();

        // The bounds: budget first, then the live cap, then (never in practice) the ids.
        let after_budget = stats.accepted.min(cfg.budget_per_step);
        let headroom = cfg.max_live.saturating_sub(n_live);
        let ids_left = usize::try_from(u64::MAX - self.next_id).unwrap_or(usize::MAX);
        let allowed = after_budget.min(headroom).min(ids_left);
        stats.dropped_budget = stats.accepted - after_budget;
        stats.dropped_cap = after_budget - allowed;
        stats.emitted = allowed;
        if allowed == 0 {
            return stats;
        }

        // A uniform random subset of size `allowed`: partial Fisher-Yates, then back to
        // row-major order so ids follow the grid.
        let n = self.accepted.len();
        if allowed < n {
            for k in 0..allowed {
                let pick = rng::index(&mut rng, k, n);
                self.accepted.swap(k, pick);
            }
            self.accepted.truncate(allowed);
            self.accepted.sort_unstable();
        }

        let h = self.shape.h();
        let extent = D::extent(&self.shape);
        // Keep spawns strictly inside, so no consumer's "left the domain" test fires on
        // a spark at birth.
        let margin = h * 1e-4;
        let lo = D::splat(margin);
        let hi = extent - D::splat(margin);
        out.reserve(allowed);
        for &idx in &self.accepted {
            let idx = idx as usize;
            let centre = D::cell_centre(&self.shape, idx);
            // The jitter fills the cell square (cube in 3D): one draw per axis, in order.
            let jitter = D::from_fn(|_| rng::centred(&mut rng));
            let position = (centre + jitter * (cfg.position_jitter * h)).max(lo).min(hi);
            let mut gas = D::velocity(velocity, position);
            if !gas.is_finite() {
                // A NaN on a neighbouring face: fall back to this cell's own (finite,
                // since its energy is) centre velocity.
                gas = D::from_vec3(centre_velocity(velocity, idx));
            }
            let kick = rng::kick::<D>(&mut rng, cfg.velocity_jitter);
            let span = cfg.radius_max - cfg.radius_min;
            let radius = (cfg.radius_min + span * rng::unit(&mut rng)).clamp(cfg.radius_min, cfg.radius_max);
            let id = self.next_id;
            self.next_id += 1;
            out.push(Spawn { id, position, velocity: gas + kick, radius, eta: cfg.eta_init });
        }
        stats
    }

    /// Writes eq. 8's `E = c_t T + 1/2 rho |u|^2` at every cell centre into
    /// `self.energy`.
    fn compute_energy(&mut self, velocity: &MacGrid, temperature: &Field) {
        let cfg = self.config;
        let nx = self.shape.nx();
        if self.shape.is_3d() {
            // Each cell's energy depends on its own faces only: chunks in parallel, the
            // same bits at any thread count.
            let t = temperature.as_slice();
            let (u, v, w) = (velocity.u.as_slice(), velocity.v.as_slice(), velocity.w.as_slice());
            let ny = self.shape.ny();
            let chunk = ff_grid::par::CHUNK;
            ff_grid::par::for_each_chunk(self.energy.as_mut_slice(), |c, cells| {
                // Walk the chunk's cells in order, x fastest, from the first one's (i, j, k).
                let base = c * chunk;
                let (mut i, mut j, mut k) = (base % nx, (base / nx) % ny, base / (nx * ny));
                for (n, cell) in cells.iter_mut().enumerate() {
                    let iu = (k * ny + j) * (nx + 1) + i;
                    let iv = (k * (ny + 1) + j) * nx + i;
                    let iw = (k * ny + j) * nx + i;
                    let uc = 0.5 * (u[iu] + u[iu + 1]);
                    let vc = 0.5 * (v[iv] + v[iv + nx]);
                    let wc = 0.5 * (w[iw] + w[iw + nx * ny]);
                    *cell = cfg.c_t * t[base + n] + 0.5 * cfg.rho * (uc * uc + vc * vc + wc * wc);
                    i += 1;
                    if i == nx {
                        i = 0;
                        j += 1;
                        if j == ny {
                            j = 0;
                            k += 1;
                        }
                    }
                }
            });
            return;
        }
        let u = velocity.u.as_slice();
        let v = velocity.v.as_slice();
        let t = temperature.as_slice();
        let e = self.energy.as_mut_slice();
        for (j, row) in e.chunks_exact_mut(nx).enumerate() {
            let u_row = &u[j * (nx + 1)..(j + 1) * (nx + 1)];
            let v_lo = &v[j * nx..(j + 1) * nx];
            let v_hi = &v[(j + 1) * nx..(j + 2) * nx];
            let t_row = &t[j * nx..(j + 1) * nx];
            for (i, cell) in row.iter_mut().enumerate() {
                let uc = 0.5 * (u_row[i] + u_row[i + 1]);
                let vc = 0.5 * (v_lo[i] + v_hi[i]);
                *cell = cfg.c_t * t_row[i] + 0.5 * cfg.rho * (uc * uc + vc * vc);
            }
        }
    }
}

// Cell indices are stored as `u32` in the candidate list.
const _: () = assert!(ff_grid::MAX_CELLS <= u32::MAX as usize);

/// Velocity at the centre of the cell with linear index `cell`: the mean of its two faces
/// on each axis (`z = 0` in 2D).
fn centre_velocity(velocity: &MacGrid, cell: usize) -> ff_grid::Vector3 {
    let s = velocity.shape();
    let (nx, ny) = (s.nx(), s.ny());
    let (i, j, k) = (cell % nx, (cell / nx) % ny, cell / (nx * ny));
    let (u, v, w) = (&velocity.u, &velocity.v, &velocity.w);
    if !s.is_3d() {
        return ff_grid::Vector3::new(
            0.5 * (u.get(i, j) + u.get(i + 1, j)),
            0.5 * (v.get(i, j) + v.get(i, j + 1)),
            0.0,
        );
    }
    ff_grid::Vector3::new(
        0.5 * (u.get3(i, j, k) + u.get3(i + 1, j, k)),
        0.5 * (v.get3(i, j, k) + v.get3(i, j + 1, k)),
        0.5 * (w.get3(i, j, k) + w.get3(i, j, k + 1)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::MAX_LIVE;
    use ff_grid::Vector;

    fn shape() -> GridShape {
        GridShape::new(8, 6).unwrap()
    }

    fn all_in() -> EmitterConfig {
        EmitterConfig {
            probability: 1.0,
            budget_per_step: usize::MAX,
            max_live: MAX_LIVE,
            ..EmitterConfig::default()
        }
    }

    #[test]
    fn energy_follows_eq_8_with_face_averages() {
        let s = shape();
        let cfg = EmitterConfig { c_t: 1.5, rho: 0.8, ..all_in() };
        let mut em = Emitter::new(s, cfg).unwrap();
        let vel = MacGrid::from_fn(s, |p| Vector::new(3.0 * p.x, -2.0 * p.y + 1.0));
        let temp = Field::from_fn(s, Lattice::Centre, |p| 4.0 * p.x + p.y);
        let mut out: Vec<Spawn> = Vec::new();
        assert!(em.previous_energy().is_none());
        em.emit(&StepContext::new(*em.shape(), 0.1, 0).at(0), &vel, &temp, 0, &mut out);
        let e = em.previous_energy().expect("recorded after the first call");
        for j in 0..s.ny() {
            for i in 0..s.nx() {
                let uc = 0.5 * (vel.u.get(i, j) + vel.u.get(i + 1, j));
                let vc = 0.5 * (vel.v.get(i, j) + vel.v.get(i, j + 1));
                let want = 1.5 * temp.get(i, j) + 0.5 * 0.8 * (uc * uc + vc * vc);
                assert!((e.get(i, j) - want).abs() <= 1e-5 * want.abs().max(1.0));
                // Linear fields: the face mean is the value at the centre.
                let c = s.cell_centre(i, j);
                assert!((uc - 3.0 * c.x).abs() < 1e-5 && (vc - (1.0 - 2.0 * c.y)).abs() < 1e-5);
            }
        }
        assert!(out.is_empty());
    }

    /// A uniformly hot grid at temperature `level`.
    fn heating(s: GridShape, level: Real) -> Field {
        Field::filled(s, Lattice::Centre, level)
    }

    #[test]
    fn first_call_only_records() {
        let s = shape();
        let mut em = Emitter::new(s, all_in()).unwrap();
        let vel = MacGrid::zeros(s);
        let mut out: Vec<Spawn> = Vec::new();
        let st = em.emit(&StepContext::new(*em.shape(), 0.1, 1).at(0), &vel, &heating(s, 5.0), 0, &mut out);
        assert_eq!(st, EmitStats::default());
        assert!(out.is_empty());
        let st = em.emit(&StepContext::new(*em.shape(), 0.1, 1).at(1), &vel, &heating(s, 6.0), 0, &mut out);
        assert_eq!(st.candidates, s.n_cells());
        assert_eq!(out.len(), s.n_cells());
    }

    #[test]
    fn bad_dt_emits_nothing_but_records() {
        let s = shape();
        let vel = MacGrid::zeros(s);
        for dt in [0.0, -0.1, Real::NAN, Real::INFINITY, Real::NEG_INFINITY] {
            let mut em = Emitter::new(s, all_in()).unwrap();
            let mut out: Vec<Spawn> = Vec::new();
            em.emit(&StepContext::new(*em.shape(), 0.1, 1).at(0), &vel, &heating(s, 5.0), 0, &mut out);
            let st =
                em.emit(&StepContext::new(*em.shape(), dt, 1).at(1), &vel, &heating(s, 9.0), 0, &mut out);
            assert_eq!(st, EmitStats::default(), "dt = {dt}");
            assert!(out.is_empty());
            // The memory moved on to T = 9: the same field again has dE/dt = 0.
            assert_eq!(em.previous_energy().unwrap().get(0, 0), 9.0);
            let st =
                em.emit(&StepContext::new(*em.shape(), 0.1, 1).at(2), &vel, &heating(s, 9.0), 0, &mut out);
            assert_eq!(st.candidates, 0, "dt = {dt}");
        }
    }

    #[test]
    fn nan_cells_never_emit() {
        let s = shape();
        let vel = MacGrid::zeros(s);
        let mut em = Emitter::new(s, all_in()).unwrap();
        let mut out: Vec<Spawn> = Vec::new();
        let mut t0 = heating(s, 3.0);
        t0.set(2, 2, Real::NAN);
        let mut t1 = heating(s, 8.0);
        t1.set(5, 3, Real::NAN);
        let t2 = heating(s, 20.0);
        em.emit(&StepContext::new(*em.shape(), 0.1, 4).at(0), &vel, &t0, 0, &mut out);
        let st = em.emit(&StepContext::new(*em.shape(), 0.1, 4).at(1), &vel, &t1, 0, &mut out);
        // (2, 2) was NaN before, (5, 3) is NaN now: neither is a candidate.
        assert_eq!(st.candidates, s.n_cells() - 2);
        let st = em.emit(&StepContext::new(*em.shape(), 0.1, 4).at(2), &vel, &t2, 0, &mut out);
        // (5, 3) was NaN at the previous call.
        assert_eq!(st.candidates, s.n_cells() - 1);
        for sp in &out {
            assert!(sp.position.is_finite() && sp.velocity.is_finite());
        }
    }

    #[test]
    fn nan_velocity_nearby_falls_back_to_cell_velocity() {
        let s = shape();
        let mut vel = MacGrid::zeros(s);
        let mut em = Emitter::new(s, EmitterConfig { velocity_jitter: 0.0, ..all_in() }).unwrap();
        let mut out: Vec<Spawn> = Vec::new();
        em.emit(&StepContext::new(*em.shape(), 0.1, 4).at(0), &vel, &heating(s, 3.0), 0, &mut out);
        // NaN on the top face of cell (3, 2) poisons cells (3, 2) and (3, 3), and the
        // bilinear samples of their neighbours.
        vel.v.set(3, 3, Real::NAN);
        em.emit(&StepContext::new(*em.shape(), 0.1, 4).at(1), &vel, &heating(s, 8.0), 0, &mut out);
        assert_eq!(out.len(), s.n_cells() - 2);
        assert!(out.iter().all(|sp| sp.velocity.is_finite()));
    }

    #[test]
    fn reset_and_restore() {
        let s = shape();
        let vel = MacGrid::zeros(s);
        let mut em = Emitter::new(s, all_in()).unwrap();
        let mut out: Vec<Spawn> = Vec::new();
        em.emit(&StepContext::new(*em.shape(), 0.1, 4).at(0), &vel, &heating(s, 3.0), 0, &mut out);
        let saved = em.previous_energy().cloned();
        let saved_id = em.next_id();
        em.reset_memory();
        assert!(em.previous_energy().is_none());
        let st = em.emit(&StepContext::new(*em.shape(), 0.1, 4).at(1), &vel, &heating(s, 8.0), 0, &mut out);
        assert_eq!(st.emitted, 0);

        // Restoring the checkpoint replays step 1 exactly like an uninterrupted run.
        let mut a = Emitter::new(s, all_in()).unwrap();
        a.restore_state(saved, saved_id).unwrap();
        let mut b = Emitter::new(s, all_in()).unwrap();
        let mut ob: Vec<Spawn> = Vec::new();
        b.emit(&StepContext::new(*b.shape(), 0.1, 4).at(0), &vel, &heating(s, 3.0), 0, &mut ob);
        let mut oa = Vec::new();
        a.emit(&StepContext::new(*a.shape(), 0.1, 4).at(1), &vel, &heating(s, 8.0), 0, &mut oa);
        b.emit(&StepContext::new(*b.shape(), 0.1, 4).at(1), &vel, &heating(s, 8.0), 0, &mut ob);
        assert!(!oa.is_empty());
        assert_eq!(oa, ob);

        a.restore_state(None, 1000).unwrap();
        assert!(a.previous_energy().is_none());
        assert_eq!(a.allocate_id(), 1000);
    }

    #[test]
    fn restore_rejects_foreign_fields() {
        let s = shape();
        let mut em = Emitter::new(s, all_in()).unwrap();
        em.allocate_id();
        let other = GridShape::new(6, 8).unwrap();
        let err = em.restore_state(Some(Field::zeros(other, Lattice::Centre)), 50).unwrap_err();
        assert!(matches!(err, EmitError::FieldMismatch { got_nx: 6, got_ny: 8, .. }), "{err}");
        let err = em.restore_state(Some(Field::zeros(s, Lattice::FaceX)), 50).unwrap_err();
        assert!(matches!(err, EmitError::FieldMismatch { got_lattice: Lattice::FaceX, .. }));
        // Unchanged on error.
        assert_eq!(em.next_id(), 1);
        assert!(em.previous_energy().is_none());
    }

    #[test]
    fn new_and_set_config_reject_invalid() {
        let bad = EmitterConfig { k_e: Real::NAN, probability: -1.0, ..all_in() };
        let err = Emitter::new(shape(), bad).unwrap_err();
        let EmitError::InvalidConfig(p) = &err else { panic!("{err}") };
        assert_eq!(p.len(), 2);
        let msg = err.to_string();
        assert!(msg.contains("k_e") && msg.contains("probability"), "{msg}");
        let mut em = Emitter::new(shape(), all_in()).unwrap();
        assert!(em.set_config(bad).is_err());
        assert_eq!(*em.config(), all_in());
    }

    #[test]
    fn warm_steps_do_not_grow_scratch() {
        let s = shape();
        let vel = MacGrid::zeros(s);
        let mut em = Emitter::new(s, EmitterConfig { budget_per_step: 5, ..all_in() }).unwrap();
        let mut out: Vec<Spawn> = Vec::with_capacity(64);
        em.emit(&StepContext::new(*em.shape(), 0.1, 4).at(0), &vel, &heating(s, 3.0), 0, &mut out);
        em.emit(&StepContext::new(*em.shape(), 0.1, 4).at(1), &vel, &heating(s, 4.0), 0, &mut out);
        let cap = em.accepted.capacity();
        let ptrs = (em.energy.as_slice().as_ptr(), em.prev.as_slice().as_ptr());
        for k in 2..20 {
            out.clear();
            let st = em.emit(
                &StepContext::new(*em.shape(), 0.1, 4).at(k),
                &vel,
                &heating(s, 3.0 + k as Real),
                0,
                &mut out,
            );
            assert_eq!(st.emitted, 5);
            assert_eq!(em.accepted.capacity(), cap);
            let now = (em.energy.as_slice().as_ptr(), em.prev.as_slice().as_ptr());
            assert!(now == ptrs || now == (ptrs.1, ptrs.0), "energy buffers reallocated");
        }
    }

    #[test]
    fn stats_add_up() {
        let s = shape();
        let vel = MacGrid::zeros(s);
        let cfg = EmitterConfig { probability: 0.5, budget_per_step: 10, max_live: 100, ..all_in() };
        let mut em = Emitter::new(s, cfg).unwrap();
        let mut out: Vec<Spawn> = Vec::new();
        em.emit(&StepContext::new(*em.shape(), 0.1, 4).at(0), &vel, &heating(s, 3.0), 0, &mut out);
        for (k, n_live) in [(1, 0), (2, 95), (3, 100), (4, 1000)] {
            out.clear();
            let st = em.emit(
                &StepContext::new(*em.shape(), 0.1, 4).at(k),
                &vel,
                &heating(s, 3.0 + k as Real),
                n_live,
                &mut out,
            );
            assert_eq!(st.candidates, s.n_cells());
            assert!(st.accepted > 10 && st.accepted < s.n_cells(), "{st:?}");
            assert_eq!(st.accepted, st.emitted + st.dropped_budget + st.dropped_cap);
            assert_eq!(st.emitted, out.len());
            assert_eq!(st.emitted, 10.min(100usize.saturating_sub(n_live)), "{st:?}");
            assert_eq!(st.dropped_budget, st.accepted - 10);
        }
    }

    #[test]
    fn ids_never_wrap() {
        let s = shape();
        let vel = MacGrid::zeros(s);
        let mut em = Emitter::new(s, all_in()).unwrap();
        let mut out: Vec<Spawn> = Vec::new();
        em.emit(&StepContext::new(*em.shape(), 0.1, 4).at(0), &vel, &heating(s, 3.0), 0, &mut out);
        em.restore_state(em.previous_energy().cloned(), u64::MAX - 3).unwrap();
        let st = em.emit(&StepContext::new(*em.shape(), 0.1, 4).at(1), &vel, &heating(s, 8.0), 0, &mut out);
        assert_eq!(st.emitted, 3);
        assert_eq!(st.dropped_cap, s.n_cells() - 3);
        assert_eq!(em.next_id(), u64::MAX);
        let ids: Vec<_> = out.iter().map(|sp| sp.id).collect();
        assert_eq!(ids, [u64::MAX - 3, u64::MAX - 2, u64::MAX - 1]);
    }
}
