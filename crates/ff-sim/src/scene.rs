//! The scene: every setting of a run, with the paper's values as defaults.

use ff_chaos::ChaosConfig;
use ff_emit::EmitterConfig;
use ff_fluid::FluidConfig;
use ff_forces::{Airflow, Buoyancy, Drag, EmberCooling, Lift, SparkVorticity, VaryingBuoyancy, Wind};
use ff_grid::problem::{Problem, check_non_negative, check_positive, check_range, into_result, nest};
use ff_grid::{MAX_COEFFICIENT, Real, Vector3};

/// The scene format version this build reads and writes.
pub const SCENE_VERSION: u32 = 1;

/// Which method drives the sparks (docs/model.md, "Two methods, one engine").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "kebab-case"))]
pub enum Method {
    /// Kim 2023: airflow, drag, lift, varying buoyancy (eqs. 10-11), spark vorticity
    /// (eq. 12) and chaotic advection (eqs. 13-16).
    #[default]
    Paper,
    /// Kim et al. 2017, the paper's "previous method": airflow, drag, lift and static
    /// buoyancy (eq. 7); no varying buoyancy, no spark vorticity, no chaos.
    Kim2017,
}

impl Method {
    /// The scene-file spelling (`paper`, `kim2017`).
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Paper => "paper",
            Method::Kim2017 => "kim2017",
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "paper" => Ok(Method::Paper),
            "kim2017" => Ok(Method::Kim2017),
            other => Err(format!("unknown method `{other}` (expected `paper` or `kim2017`)")),
        }
    }
}

/// Spark life and integration settings.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct SparkParams {
    /// Grid temperature that maps to a normalised spark temperature of 1
    /// (`T_i = clamp(T / t_max, 0, 1)`); the source temperature by default.
    pub t_max: Real,
    /// Sparks older than this (seconds) die.
    pub max_age: Real,
    /// Sparks whose normalised temperature is below this die (0 disables; sparks in cool
    /// air are what the paper is about, so it is off by default).
    pub glow_threshold: Real,
    /// Speed limit (domain units per second) guarding eq. 13 against blow-up.
    pub speed_limit: Real,
    /// Spark material density; `0` uses unit mass (forces are accelerations, as the paper
    /// integrates them), a positive value divides forces by `density 4/3 pi r^3`.
    pub mass_density: Real,
    /// Normalised temperature below which a spark counts as "in cool air" in the metrics.
    pub cool_threshold: Real,
}

impl Default for SparkParams {
    fn default() -> Self {
        Self {
            t_max: 5.0,
            max_age: 8.0,
            glow_threshold: 0.0,
            speed_limit: 1.5,
            mass_density: 0.0,
            cool_threshold: 0.05,
        }
    }
}

/// The coefficients of every built-in force (each type documents its equation).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct ForceParams {
    /// Eq. 4.
    pub airflow: Airflow,
    /// Eq. 5.
    pub drag: Drag,
    /// Eq. 6.
    pub lift: Lift,
    /// Eq. 7 (the `kim2017` method).
    pub buoyancy: Buoyancy,
    /// Eqs. 10-11 (the `paper` method).
    pub varying_buoyancy: VaryingBuoyancy,
    /// Eq. 12 (the `paper` method).
    pub vorticity: SparkVorticity,
    /// Each spark's own temperature, cooling toward the gas around it (not in the paper;
    /// absent: off, and the sparks glow by the gas temperature as the paper's forces
    /// read it). Either method.
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Option::is_none"))]
    pub ember_cooling: Option<EmberCooling>,
}

/// The perspective camera of 3D frames (2D frames are drawn flat and ignore it).
///
/// Absent from a scene, [`Camera::framing`] places one that sees the whole domain in a
/// three-quarter view: from the front, a little to the side and above, looking at the
/// box's centre.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(deny_unknown_fields))]
pub struct Camera {
    /// Eye position `[x, y, z]`, domain units (y up).
    pub position: [Real; 3],
    /// The point looked at, domain units.
    pub target: [Real; 3],
    /// Vertical field of view, degrees, in `(0, 170]`.
    #[cfg_attr(feature = "serde", serde(default = "default_fov"))]
    pub fov: Real,
}

#[cfg(feature = "serde")]
fn default_fov() -> Real {
    Camera::DEFAULT_FOV
}

impl Camera {
    /// The default vertical field of view, degrees.
    pub const DEFAULT_FOV: Real = 40.0;

    /// How far the default view turns from the front axis toward `-x`, degrees.
    pub const FRAMING_AZIMUTH: Real = 25.0;
    /// How far the default view looks down from the horizontal, degrees.
    pub const FRAMING_ELEVATION: Real = 12.0;

    /// A camera that frames a domain of size `extent` (`[x, y, z]`, domain units): a
    /// three-quarter view from the front (`-z`) side, turned [`Camera::FRAMING_AZIMUTH`]
    /// toward `-x` and raised [`Camera::FRAMING_ELEVATION`], looking at the box's centre
    /// from just far enough that every corner of the box lies within 90% of the vertical
    /// field of view [`Camera::DEFAULT_FOV`] up and down, and within 90% of a 16:9 frame
    /// across (the widest frame a renderer is expected to give a wide box).
    ///
    /// ```
    /// let cam = ff_sim::Camera::framing([1.0, 1.5, 1.0]);
    /// assert_eq!(cam.target, [0.5, 0.75, 0.5]);
    /// assert!(cam.position[2] < 0.0);
    /// // From the front-left and a little above.
    /// assert!(cam.position[0] < 0.5 && cam.position[1] > 0.75);
    /// ```
    #[must_use]
    pub fn framing(extent: [Real; 3]) -> Self {
        let [ex, ey, ez] = extent;
        let target = Vector3::new(0.5 * ex, 0.5 * ey, 0.5 * ez);
        let (az, el) = (Self::FRAMING_AZIMUTH.to_radians(), Self::FRAMING_ELEVATION.to_radians());
        // From the target toward the eye, and the camera's axes.
        let back = Vector3::new(-az.sin() * el.cos(), el.sin(), -az.cos() * el.cos());
        let forward = -back;
        let right = Vector3::Y.cross(forward).normalize();
        let up = forward.cross(right);
        let reach = 0.9 * (Self::DEFAULT_FOV.to_radians() * 0.5).tan();
        let across = reach * 16.0 / 9.0;
        // The eye at distance `d` sees a corner at `c` (relative to the target) within
        // the margins where `|c.up| <= reach (d + c.forward)` and
        // `|c.right| <= across (d + c.forward)`.
        let mut distance: Real = 0.0;
        for corner in 0..8 {
            let c = Vector3::new(
                if corner & 1 == 0 { -0.5 * ex } else { 0.5 * ex },
                if corner & 2 == 0 { -0.5 * ey } else { 0.5 * ey },
                if corner & 4 == 0 { -0.5 * ez } else { 0.5 * ez },
            );
            let side = (c.dot(right).abs() / across).max(c.dot(up).abs() / reach);
            distance = distance.max(side - c.dot(forward));
        }
        let position = target + back * distance;
        Self { position: position.to_array(), target: target.to_array(), fov: Self::DEFAULT_FOV }
    }

    /// Every problem of the camera, each naming its field.
    pub fn validate(&self) -> Result<(), Vec<Problem>> {
        let mut out = Vec::new();
        for (name, v) in [("position", self.position), ("target", self.target)] {
            if v.iter().any(|x| !x.is_finite() || x.abs() > 1e6) {
                out.push(Problem::new(name, format!("must be three finite numbers within 1e6, got {v:?}")));
            }
        }
        if self.position == self.target {
            out.push(Problem::new(
                "target",
                "must differ from position (the camera looks from position at target)",
            ));
        }
        check_range(&mut out, "fov", self.fov, 1e-3, 170.0);
        into_result(out)
    }
}

/// Every setting of a run. `Default` is the paper's rising flame: 256 x 256, `dt = 0.1`,
/// the `paper` method.
///
/// With the `serde` feature a scene (de)serialises as the scene file format: unknown keys
/// are rejected, a missing key takes the paper's value. [`Scene::validate`] names every
/// problem by its dotted path.
///
/// ```
/// use ff_sim::{Method, Scene};
///
/// let mut scene = Scene { method: Method::Kim2017, seed: 7, ..Scene::default() };
/// scene.fluid.nx = 64;
/// scene.fluid.ny = 48;
/// assert!(scene.validate().is_ok());
///
/// scene.fluid.dt = -1.0;
/// scene.forces.drag.k_drag = f32::NAN;
/// let problems = scene.validate().unwrap_err();
/// let paths: Vec<&str> = problems.iter().map(|p| p.path.as_str()).collect();
/// assert_eq!(paths, ["fluid.dt", "forces.drag.k_drag"]);
/// ```
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
pub struct Scene {
    /// Format version; must be [`SCENE_VERSION`].
    pub version: u32,
    /// A name for logs and file headers.
    pub name: String,
    /// Spark method.
    pub method: Method,
    /// Seed of every random choice: emission, chaos and the inlet flicker.
    pub seed: u64,
    /// Frames a run writes by default (one frame is one step of `fluid.dt`).
    pub frames: usize,
    /// The flame: grid, time step, sources, solver.
    pub fluid: FluidConfig,
    /// Spark life and integration.
    pub sparks: SparkParams,
    /// Emission (eqs. 8-9) and its bounds.
    pub emission: EmitterConfig,
    /// Force coefficients.
    pub forces: ForceParams,
    /// Chaotic advection (eqs. 13-16); used by the `paper` method.
    pub chaos: ChaosConfig,
    /// A steady wind on the sparks and the gas (absent: still air).
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Option::is_none"))]
    pub wind: Option<Wind>,
    /// The camera of 3D frames (absent: [`Camera::framing`] of the domain).
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Option::is_none"))]
    pub camera: Option<Camera>,
    /// Metres per domain unit in exported files (USD `metersPerUnit`); absent: 1, the
    /// domain is 1 m wide. Scale it to place the effect in a shot (0.5: a 50 cm campfire).
    /// It changes no simulated number.
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Option::is_none"))]
    pub meters_per_unit: Option<Real>,
}

impl Default for Scene {
    fn default() -> Self {
        Self {
            version: SCENE_VERSION,
            name: "rising-flame".into(),
            method: Method::Paper,
            seed: 1,
            frames: 300,
            fluid: FluidConfig::default(),
            sparks: SparkParams::default(),
            emission: EmitterConfig::default(),
            forces: ForceParams::default(),
            chaos: ChaosConfig::default(),
            wind: None,
            camera: None,
            meters_per_unit: None,
        }
    }
}

impl SparkParams {
    /// Every problem of the spark settings, each naming its field.
    pub fn validate(&self) -> Result<(), Vec<Problem>> {
        let mut out = Vec::new();
        check_positive(&mut out, "t_max", self.t_max, MAX_COEFFICIENT);
        check_non_negative(&mut out, "max_age", self.max_age);
        check_range(&mut out, "glow_threshold", self.glow_threshold, 0.0, 1.0);
        check_positive(&mut out, "speed_limit", self.speed_limit, MAX_COEFFICIENT);
        check_non_negative(&mut out, "mass_density", self.mass_density);
        check_range(&mut out, "cool_threshold", self.cool_threshold, 0.0, 1.0);
        into_result(out)
    }
}

impl ForceParams {
    /// Every problem of the force coefficients, each under its force's key
    /// (`drag.k_drag`); each force validates its own parameters.
    pub fn validate(&self) -> Result<(), Vec<Problem>> {
        let mut out = Vec::new();
        nest(&mut out, "airflow", self.airflow.validate());
        nest(&mut out, "drag", self.drag.validate());
        nest(&mut out, "lift", self.lift.validate());
        nest(&mut out, "buoyancy", self.buoyancy.validate());
        nest(&mut out, "varying_buoyancy", self.varying_buoyancy.validate());
        nest(&mut out, "vorticity", self.vorticity.validate());
        if let Some(e) = &self.ember_cooling {
            nest(&mut out, "ember_cooling", e.validate());
        }
        into_result(out)
    }
}

impl Scene {
    /// The most frames a scene may ask for: a run keeps every frame's statistics (some
    /// 2 KB a frame), so a million frames is about 2 GB; more is refused before anything
    /// is allocated.
    pub const MAX_FRAMES: usize = 1_000_000;

    /// A fingerprint of every setting: FNV-1a of the scene serialised as JSON (every
    /// float written in its shortest exact form), so two scenes with equal fingerprints
    /// run the same simulation. Stable across builds as long as the scene format is:
    /// unlike `Debug` text, the serialised form is the format scene files are read in.
    #[cfg(feature = "serde")]
    #[must_use]
    pub fn fingerprint(&self) -> u64 {
        // Serialising plain data to a vector cannot fail; an error would mean a broken
        // `Serialize` impl, and the empty text still gives a (wrong but stable) hash.
        let bytes = serde_json::to_vec(self).unwrap_or_default();
        crate::checkpoint::fnv1a(&bytes)
    }

    /// Metres per domain unit in exported files: [`Scene::meters_per_unit`], 1 when absent.
    ///
    /// ```
    /// let mut scene = ff_sim::Scene::default();
    /// assert_eq!(scene.meters_per_unit(), 1.0);
    /// scene.meters_per_unit = Some(0.5);
    /// assert_eq!(scene.meters_per_unit(), 0.5);
    /// ```
    #[must_use]
    pub fn meters_per_unit(&self) -> Real {
        self.meters_per_unit.unwrap_or(1.0)
    }

    /// The scene's dimension: 3 when `fluid.nz` is set, else 2.
    #[must_use]
    pub fn dim(&self) -> usize {
        if self.fluid.nz.is_some() { 3 } else { 2 }
    }

    /// Every problem of the scene, each naming its field by its dotted path
    /// (`fluid.dt`, `forces.drag.k_drag`, `fluid.sources[0].region.radius`): the
    /// version, the frame count, then each part's own validation nested under its key.
    pub fn validate(&self) -> Result<(), Vec<Problem>> {
        let mut out = Vec::new();
        if self.version != SCENE_VERSION {
            out.push(Problem::new(
                "version",
                format!("this build reads version {SCENE_VERSION}, got {}", self.version),
            ));
        }
        if self.frames > Self::MAX_FRAMES {
            out.push(Problem::new(
                "frames",
                format!("must be at most {}, got {}", Self::MAX_FRAMES, self.frames),
            ));
        }
        nest(&mut out, "fluid", self.fluid.validate());
        nest(&mut out, "emission", self.emission.validate());
        nest(&mut out, "chaos", self.chaos.validate());
        nest(&mut out, "sparks", self.sparks.validate());
        nest(&mut out, "forces", self.forces.validate());
        if let Some(w) = &self.wind {
            nest(&mut out, "wind", w.validate());
            if self.dim() == 2 && w.velocity[2] != 0.0 {
                out.push(Problem::new("wind.velocity[2]", "a 2D scene (no fluid.nz) has no z: give [x, y]"));
            }
        }
        if let Some(c) = &self.camera {
            nest(&mut out, "camera", c.validate());
        }
        if let Some(m) = self.meters_per_unit {
            check_positive(&mut out, "meters_per_unit", m, 1e9);
        }
        into_result(out)
    }
}
