//! A synthetic 3D flame and its sparks, shared by the 3D frame tests, the 3D frame
//! benchmark and the `plume3d` example: a hot column rising from a burner, widening,
//! cooling and breaking into tongues, with sparks climbing it on helices and some thrown
//! out of it.
#![allow(dead_code, reason = "each target uses its own subset of these helpers")]

use ff_forces::SparkKind;
use ff_grid::{Field, GridShape, Lattice, Real, Vector3};
use fireflake::render::{FrameInput, SparkView};
use fireflake::render3d::FrameInput3;

/// The plume's hottest gas, in units of `T_MAX`.
pub(crate) const T_MAX: Real = 5.0;

/// Smooth value noise in `[-1, 1]`: hashed values on the integer lattice, blended with a
/// smoothstep.
fn noise(p: Vector3) -> Real {
    let f = p.floor();
    let t = p - f;
    let t = t * t * (Vector3::splat(3.0) - 2.0 * t);
    let (i, j, k) = (f.x as i64, f.y as i64, f.z as i64);
    let v = |a: i64, b: i64, c: i64| {
        let h = (a.wrapping_mul(73_856_093) ^ b.wrapping_mul(19_349_663) ^ c.wrapping_mul(83_492_791)) as u64;
        2.0 * unit(h) - 1.0
    };
    let lerp = |a: Real, b: Real, t: Real| a + (b - a) * t;
    let x00 = lerp(v(i, j, k), v(i + 1, j, k), t.x);
    let x10 = lerp(v(i, j + 1, k), v(i + 1, j + 1, k), t.x);
    let x01 = lerp(v(i, j, k + 1), v(i + 1, j, k + 1), t.x);
    let x11 = lerp(v(i, j + 1, k + 1), v(i + 1, j + 1, k + 1), t.x);
    lerp(lerp(x00, x10, t.y), lerp(x01, x11, t.y), t.z)
}

/// Four octaves of [`noise`], stretched along y as rising gas is.
fn turbulence(p: Vector3) -> Real {
    let mut sum = 0.0;
    let (mut amp, mut freq) = (0.55, 7.0);
    for o in 0..4 {
        let q = Vector3::new(p.x * freq, p.y * freq * 0.55, p.z * freq) + Vector3::splat(17.3 * o as Real);
        sum += amp * noise(q);
        amp *= 0.5;
        freq *= 2.1;
    }
    sum
}

/// The flame's temperature on a grid of `shape` (3D, y up), well above [`T_MAX`] in the
/// core over the burner.
pub(crate) fn plume_temperature(shape: GridShape) -> Field {
    let e = shape.extent3();
    let (cx, cz) = (0.5 * e.x, 0.5 * e.z);
    Field::from_fn3(shape, Lattice::Centre, |p| {
        // Height above the burner, in domain units.
        let y = p.y - 0.05;
        if y < -0.05 {
            return 0.0;
        }
        let y = y.max(0.0);
        // The gas is pushed around as it rises: the column sways, and each point is read
        // from a warped place.
        let warp =
            Vector3::new(turbulence(p + Vector3::splat(3.1)), 0.0, turbulence(p + Vector3::splat(7.9)));
        let q = p + warp * (0.02 + 0.1 * y);
        let (ox, oz) = (cx + 0.04 * (6.0 * y + 0.4).sin() * y, cz + 0.03 * (4.5 * y + 1.1).cos() * y);
        let (dx, dz) = (q.x - ox, q.z - oz);
        let r2 = dx * dx + dz * dz;
        // The base spreads over a wide burner; the column narrows into tongues, then
        // widens as it cools.
        let width = 0.1 - 0.08 * y + 0.16 * y * y;
        let radial = (-r2 / (2.0 * width * width)).exp();
        // Hot at the base (after a short ignition), cooling with height.
        let along = (1.0 - (-(y + 0.05) / 0.05).exp()) * (-y / 0.36).exp();
        // Tongues: lobes that turn as they rise, stronger higher up.
        let angle = dz.atan2(dx);
        let tongues = 1.0 + (0.2 + 1.2 * y) * (3.0 * angle - 9.0 * y).sin();
        let detail = 1.0 + (0.35 + 1.2 * y) * turbulence(q * 1.3);
        (1.5 * T_MAX * radial * along * tongues.max(0.0) * detail).max(0.0)
    })
}

/// `n` sparks of the plume: the columns a frame reads, `V` the vector of the dimension
/// (3D by default; [`PlumeSparks2`] in 2D).
#[derive(Debug, Clone)]
pub(crate) struct PlumeSparks<V = Vector3> {
    /// Positions.
    pub(crate) positions: Vec<V>,
    /// Velocities.
    pub(crate) velocities: Vec<V>,
    /// Radii.
    pub(crate) radii: Vec<Real>,
    /// Normalised gas temperature at each spark.
    pub(crate) temperatures: Vec<Real>,
    /// Kinds: those thrown far out of the column dispersed.
    pub(crate) kinds: Vec<SparkKind>,
    /// Ages.
    pub(crate) ages: Vec<Real>,
}

/// The 2D plume's sparks.
pub(crate) type PlumeSparks2 = PlumeSparks<ff_grid::Vector>;

impl<V> PlumeSparks<V> {
    /// No sparks, room for `n`.
    fn with_capacity(n: usize) -> Self {
        Self {
            positions: Vec::with_capacity(n),
            velocities: Vec::with_capacity(n),
            radii: Vec::with_capacity(n),
            temperatures: Vec::with_capacity(n),
            kinds: Vec::with_capacity(n),
            ages: Vec::with_capacity(n),
        }
    }
}

impl PlumeSparks {
    /// The 3D frame of these sparks over `temperature` (no ember column), a step of `dt`
    /// and a life of `max_age` seconds.
    pub(crate) fn input3<'a>(&'a self, temperature: &'a Field, dt: Real, max_age: Real) -> FrameInput3<'a> {
        FrameInput3 {
            temperature,
            positions: &self.positions,
            velocities: &self.velocities,
            radii: &self.radii,
            temperatures: &self.temperatures,
            kinds: &self.kinds,
            ages: &self.ages,
            ember: None,
            t_max: T_MAX,
            dt,
            max_age,
        }
    }
}

impl PlumeSparks2 {
    /// The 2D frame of these sparks over `temperature` (no ember column), a step of `dt`
    /// and a life of `max_age` seconds.
    pub(crate) fn input<'a>(&'a self, temperature: &'a Field, dt: Real, max_age: Real) -> FrameInput<'a> {
        let sparks = SparkView {
            positions: &self.positions,
            velocities: &self.velocities,
            radii: &self.radii,
            temperatures: &self.temperatures,
            kinds: &self.kinds,
            ages: &self.ages,
            ember: None,
        };
        FrameInput { temperature, sparks, t_max: T_MAX, dt, max_age }
    }
}

/// A small deterministic generator (SplitMix64) for the sparks' parameters.
fn unit(seed: u64) -> Real {
    let mut z = seed.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    ((z ^ (z >> 31)) >> 40) as Real / (1u64 << 24) as Real
}

/// `n` sparks climbing the plume of `temperature` on helices that open as they rise.
pub(crate) fn plume_sparks(temperature: &Field, n: usize) -> PlumeSparks {
    let e = temperature.shape().extent3();
    let mut s = PlumeSparks::with_capacity(n);
    for i in 0..n as u64 {
        let u = |k: u64| unit(i * 8 + k);
        let rise = 0.12 + 0.16 * u(0);
        let age = 0.05 + 4.0 * u(1);
        let y = 0.06 + rise * age;
        let thrown = u(2) < 0.25;
        let r0 = 0.02 + 0.06 * u(3) + if thrown { 0.08 * age } else { 0.02 * age };
        let turn = (2.0 + 3.0 * u(4)) * if u(5) < 0.5 { 1.0 } else { -1.0 };
        let phase = std::f32::consts::TAU * u(6) + turn * age;
        let (sn, cs) = phase.sin_cos();
        let p = Vector3::new(0.5 * e.x + r0 * cs, y, 0.5 * e.z + r0 * sn);
        let vy = rise;
        let out = if thrown { 0.08 } else { 0.02 };
        let v = Vector3::new(-r0 * turn * sn + out * cs, vy, r0 * turn * cs + out * sn);
        let t = (temperature.sample3(p) / T_MAX).clamp(0.0, 1.0);
        s.positions.push(p);
        s.velocities.push(v);
        s.radii.push(0.002 + 0.004 * u(7));
        s.temperatures.push(t);
        s.kinds.push(if thrown { SparkKind::Dispersed } else { SparkKind::NearFlame });
        s.ages.push(age);
    }
    s
}

/// The flame's temperature on a 2D grid of `shape` (y up): the plume's section through
/// its axis, a hot column over the burner that sways, narrows into tongues and widens as
/// it cools, well above [`T_MAX`] in the core.
pub(crate) fn plume_temperature_2d(shape: GridShape) -> Field {
    Field::from_fn(shape, Lattice::Centre, |p| {
        let y = (p.y - 0.05).max(0.0);
        if p.y < 0.0 {
            return 0.0;
        }
        let q = Vector3::new(p.x, p.y, 0.37);
        let warp = turbulence(q + Vector3::splat(3.1));
        let x = p.x + warp * (0.02 + 0.1 * y);
        let dx = x - (0.5 + 0.04 * (6.0 * y + 0.4).sin() * y);
        let width = 0.1 - 0.08 * y + 0.16 * y * y;
        let radial = (-dx * dx / (2.0 * width * width)).exp();
        let along = (1.0 - (-(y + 0.05) / 0.05).exp()) * (-y / 0.45).exp();
        let tongues = 1.0 + (0.2 + 1.0 * y) * (9.0 * dx / width - 7.0 * y).sin();
        let detail = 1.0 + (0.35 + 1.2 * y) * turbulence(Vector3::new(x, p.y, 0.37) * 1.3);
        (1.5 * T_MAX * radial * along * tongues.max(0.0) * detail).max(0.0)
    })
}

/// `n` sparks over the 2D plume of `temperature` (a unit-wide domain), spread as a
/// default scene's are after a few seconds: nine in ten thrown out of the column and
/// drifting over most of the frame in every direction, mostly in cool air, at 0.05 to
/// 0.8 units a second (median about 0.3), the rest climbing the hot column; the
/// emission's radii (0.002 to 0.006), ages up to the default 8 s life, more of them
/// young; each glowing by the gas around it.
pub(crate) fn plume_sparks_2d(temperature: &Field, n: usize) -> PlumeSparks2 {
    use ff_grid::Vector;
    let mut s = PlumeSparks2::with_capacity(n);
    for i in 0..n as u64 {
        let u = |k: u64| unit(i * 8 + k);
        let thrown = u(0) < 0.9;
        let side = 2.0 * u(1) - 1.0;
        let (p, v) = if thrown {
            let y = 0.05 + 0.9 * u(2);
            let x = 0.5 + (0.15 + 0.3 * y) * side * side.abs().sqrt().sqrt();
            let speed = 0.04 + 0.75 * u(3).powf(1.3);
            let (sn, cs) = (std::f32::consts::TAU * u(4)).sin_cos();
            (Vector::new(x, y), Vector::new(speed * cs, speed * sn + 0.05))
        } else {
            let y = 0.04 + 0.56 * u(2);
            let x = 0.5 + (0.03 + 0.1 * y) * side;
            (Vector::new(x, y), Vector::new(0.15 * (2.0 * u(4) - 1.0), 0.3 + 0.5 * u(3)))
        };
        let p = Vector::new(p.x.clamp(0.001, 0.999), p.y);
        s.positions.push(p);
        s.velocities.push(v);
        s.radii.push(0.002 + 0.004 * u(5));
        s.temperatures.push((temperature.sample(p) / T_MAX).clamp(0.0, 1.0));
        s.kinds.push(if thrown { SparkKind::Dispersed } else { SparkKind::NearFlame });
        s.ages.push((0.1 + 6.5 * u(6).powf(1.5)).min(7.9));
    }
    s
}
