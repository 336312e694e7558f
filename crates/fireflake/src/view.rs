//! `fireflake view`: the scene in a live window, steered from the keyboard and mouse.
//!
//! [`Viewer`] is the part that knows no window: it holds the simulation (two, side by
//! side, under `b`), applies each [`Action`] and draws the clean frame with the same
//! renderer and settings as `run` ([`FrameRenderer`]), so the frame it saves is the
//! picture `run` writes for the same step. [`overlay`] draws the figures and keys over a
//! copy of it for the screen only. The window itself (winit and softbuffer, drawn on the
//! CPU) is in the `window` module, built with the `view` feature.

use std::path::{Path, PathBuf};
use std::time::Instant;

use ff_grid::Real;
use ff_sim::{Camera, Dim, Method, Scene, Simulation};
use image::RgbImage;

use crate::compare::{METHODS, side_by_side};
use crate::error::{CliError, CliResult};
use crate::font;
use crate::frames::{FrameCopy, FrameRenderer};
use crate::render::{ColorBy, RenderSettings, encode_png};
use crate::scene_file::LoadedScene;
use crate::session::{self, secs};

#[cfg(feature = "view")]
mod window;

/// The message of `fireflake view` where no window can be opened (exit 4).
pub const NO_DISPLAY: &str =
    "no display: set DISPLAY or WAYLAND_DISPLAY, or use fireflake run to write frames";

/// The message of `fireflake view` in a build without the `view` feature (exit 2).
pub const NO_VIEW_FEATURE: &str = "this fireflake was built without the `view` feature, so it has no window: \
rebuild with `--features view` (on by default), or use fireflake run to write frames";

/// How much `+`/`-` change the chaos `phi`.
pub const PHI_STEP: Real = 0.05;
/// How much `[`/`]` change the emission threshold `k_e`.
pub const K_E_STEP: Real = 0.1;

/// The keys and what they do, as the help overlay and `docs/cli.md` list them.
pub const KEYS: &[(&str, &str)] = &[
    ("space", "pause or resume"),
    (".", "one step (pauses)"),
    ("m", "switch method, from the current state"),
    ("b", "both methods side by side, from the current state"),
    ("c", "next colour mode (glow, kind, speed)"),
    ("left drag", "move the flame source"),
    ("right drag", "orbit the camera (3d)"),
    ("wheel", "zoom (3d)"),
    ("r", "restart with the current values"),
    ("s", "save the frame as view_nnnnn.png"),
    ("+ -", "chaos phi up, down"),
    ("[ ]", "emission k_e down, up"),
    ("h", "show or hide the keys"),
    ("q esc", "close"),
];

/// What `view` does.
#[derive(Debug, Clone)]
pub struct ViewPlan {
    /// The validated scene (overrides applied).
    pub scene: LoadedScene,
    /// The frame settings, as `run` takes them.
    pub render: RenderSettings,
    /// Close after this many simulated frames and print the frame rate.
    pub quit_after: Option<u64>,
    /// Start paused, on the flame before its first step.
    pub paused: bool,
    /// Where `s` saves frames.
    pub save_dir: PathBuf,
    /// Print nothing but errors.
    pub quiet: bool,
}

/// Opens the window and runs the scene until it is closed: exit 0, or exit 4 when there
/// is no display.
pub fn view(plan: &ViewPlan) -> CliResult<()> {
    #[cfg(feature = "view")]
    {
        window::run(plan)
    }
    #[cfg(not(feature = "view"))]
    {
        let _ = plan;
        Err(CliError::usage(NO_VIEW_FEATURE))
    }
}

/// Whether the environment names a display server (`DISPLAY` or `WAYLAND_DISPLAY`, not
/// empty).
#[must_use]
pub fn display_named() -> bool {
    ["DISPLAY", "WAYLAND_DISPLAY"].iter().any(|v| std::env::var_os(v).is_some_and(|s| !s.is_empty()))
}

/// One thing the keys and mouse ask for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// Pause or resume (`space`).
    TogglePause,
    /// One step, pausing (`.`).
    StepOnce,
    /// The other method from the current state (`m`).
    SwitchMethod,
    /// Both methods side by side from the current state, or back to one (`b`).
    ToggleBoth,
    /// The next colour mode (`c`).
    CycleColor,
    /// Restart from an empty flame with the current values (`r`).
    Restart,
    /// Save the current frame (`s`).
    Save,
    /// Change the chaos `phi` by this much (`+`, `-`).
    Phi(Real),
    /// Change the emission threshold `k_e` by this much (`[`, `]`).
    KE(Real),
    /// Move the flame source to this point of the frame, as fractions of its width and
    /// height from the top-left corner (2D), or by this drag, as fractions of the frame
    /// (3D: across the floor, as the camera sees it). Left drag.
    MoveSource {
        /// The point (2D) or drag (3D), x.
        x: f32,
        /// The point (2D) or drag (3D), y (down).
        y: f32,
        /// Whether this is a drag (3D) rather than a point.
        drag: bool,
    },
    /// Orbit the camera by this drag, fractions of the frame (right drag, 3D).
    Orbit {
        /// Across.
        dx: f32,
        /// Down.
        dy: f32,
    },
    /// Zoom the camera: wheel lines, positive toward the flame (3D).
    Zoom(f32),
}

/// The values the keys change and the figures the overlay shows.
#[derive(Debug, Clone, PartialEq)]
pub struct Status {
    /// Frames simulated since the start (or the last restart).
    pub frame: u64,
    /// Live sparks (left panel under `b`).
    pub live: usize,
    /// The last step's time, milliseconds.
    pub step_ms: f64,
    /// The method (the left panel's under `b`).
    pub method: Method,
    /// Both methods side by side.
    pub both: bool,
    /// The chaos `phi`.
    pub phi: Real,
    /// The emission threshold `k_e`.
    pub k_e: Real,
    /// The colour mode.
    pub color_by: ColorBy,
    /// Paused.
    pub paused: bool,
    /// Why the simulation stopped, when it diverged.
    pub diverged: Option<String>,
}

/// The simulation(s) of a view, their renderers and the clean frame.
pub struct Viewer<D: Dim> {
    /// The scene with the current values (method, phi, k_e, sources).
    scene: Scene,
    /// One simulation, or under `b` one per method of [`METHODS`].
    sims: Vec<Simulation<D>>,
    renderers: Vec<FrameRenderer>,
    settings: RenderSettings,
    /// The 3D camera (`None` in 2D).
    camera: Option<Camera>,
    frame: u64,
    /// The frame [`Viewer::image`] shows, and its live sparks.
    drawn_frame: u64,
    drawn_live: usize,
    step_ms: f64,
    paused: bool,
    diverged: Option<String>,
    image: RgbImage,
}

impl<D: Dim> std::fmt::Debug for Viewer<D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Viewer").field("status", &self.status()).finish_non_exhaustive()
    }
}

fn next_color(c: ColorBy) -> ColorBy {
    match c {
        ColorBy::Glow => ColorBy::Kind,
        ColorBy::Kind => ColorBy::Speed,
        ColorBy::Speed => ColorBy::Glow,
    }
}

/// The name of a colour mode, as `--color-by` spells it.
#[must_use]
pub fn color_name(c: ColorBy) -> &'static str {
    match c {
        ColorBy::Glow => "glow",
        ColorBy::Kind => "kind",
        ColorBy::Speed => "speed",
    }
}

impl<D: Dim> Viewer<D> {
    /// A viewer of the validated scene `doc`, drawn with `settings`, before its first step.
    pub fn new(doc: &Scene, settings: RenderSettings, paused: bool) -> CliResult<Self> {
        let sim = session::build_sim::<D>(doc, true)?;
        let camera = sim.fluid().shape().is_3d().then(|| {
            let e = sim.fluid().shape().extent3();
            doc.camera.unwrap_or_else(|| Camera::framing([e.x, e.y, e.z]))
        });
        let mut v = Self {
            scene: doc.clone(),
            sims: vec![sim],
            renderers: Vec::new(),
            settings,
            camera,
            frame: 0,
            drawn_frame: 0,
            drawn_live: 0,
            step_ms: 0.0,
            paused,
            diverged: None,
            image: RgbImage::new(1, 1),
        };
        v.new_renderers();
        v.draw();
        Ok(v)
    }

    fn new_renderers(&mut self) {
        self.renderers = self
            .sims
            .iter()
            .map(|s| FrameRenderer::new(*s.fluid().shape(), self.camera, self.settings))
            .collect();
    }

    /// The clean frame: what `run` draws for this step with the same settings (both
    /// methods side by side under `b`, labelled as `compare` labels them).
    #[must_use]
    pub fn image(&self) -> &RgbImage {
        &self.image
    }

    /// Whether the simulation advances by itself.
    #[must_use]
    pub fn running(&self) -> bool {
        !self.paused && self.diverged.is_none()
    }

    /// The current values and figures.
    #[must_use]
    pub fn status(&self) -> Status {
        Status {
            frame: self.drawn_frame,
            live: self.drawn_live,
            step_ms: self.step_ms,
            method: self.sims[0].scene().method,
            both: self.sims.len() == 2,
            phi: self.scene.chaos.phi,
            k_e: self.scene.emission.k_e,
            color_by: self.settings.color_by,
            paused: self.paused,
            diverged: self.diverged.clone(),
        }
    }

    /// Draws the current state into [`Viewer::image`].
    fn draw(&mut self) {
        let copies: Vec<FrameCopy<D>> = self.sims.iter().map(FrameCopy::of).collect();
        let renderers = &mut self.renderers;
        let images = ff_grid::par::in_pool(|| render_all(renderers, &copies));
        self.show(images, &copies);
        self.drawn_frame = self.frame;
    }

    /// Puts the drawn frames of `copies` in [`Viewer::image`] (both methods side by side
    /// under `b`, labelled as `compare` labels them).
    fn show(&mut self, images: Vec<RgbImage>, copies: &[FrameCopy<D>]) {
        self.drawn_live = copies.first().map_or(0, FrameCopy::live);
        self.image = match images.as_slice() {
            [a, b] => side_by_side(a, b, [METHODS[0].as_str(), METHODS[1].as_str()]),
            _ => images.into_iter().next().unwrap_or_else(|| RgbImage::new(1, 1)),
        };
    }

    /// Steps every simulation; returns the step's seconds. A divergence pauses the view
    /// and says so (`r` restarts).
    fn step_sims(sims: &mut [Simulation<D>]) -> (Vec<Result<ff_sim::StepReport, ff_sim::Diverged>>, f64) {
        let t0 = Instant::now();
        let results = match sims {
            [a, b] => {
                let (ra, rb) = rayon::join(|| a.step(), || b.step());
                vec![ra, rb]
            }
            sims => sims.iter_mut().map(Simulation::step).collect(),
        };
        (results, secs(t0.elapsed()))
    }

    /// Records the step's results: the frame count, or the divergence.
    fn stepped(&mut self, results: &[Result<ff_sim::StepReport, ff_sim::Diverged>], step_s: f64) -> bool {
        self.step_ms = step_s * 1e3;
        for (r, sim) in results.iter().zip(&self.sims) {
            if let Err(d) = r {
                let what = format!("{} ({})", self.scene.name, sim.scene().method);
                self.diverged = Some(session::diverged_error(d, &what).message);
            }
        }
        if self.diverged.is_none() {
            self.frame += 1;
        }
        self.diverged.is_none()
    }

    /// One step of every simulation, then its frame is drawn (a single step, `.`).
    pub fn step(&mut self) {
        if self.diverged.is_some() {
            return;
        }
        let (results, step_s) = Self::step_sims(&mut self.sims);
        if self.stepped(&results, step_s) {
            self.draw();
        }
    }

    /// One step of every simulation while the frame before it is drawn, as `run` draws
    /// frame k while it simulates frame k + 1: [`Viewer::image`] is then the frame before
    /// the simulation's state, and [`Viewer::status`] describes that frame. The next
    /// action (or [`Viewer::flush`]) first draws the state itself.
    pub fn advance(&mut self) {
        if self.diverged.is_some() {
            return;
        }
        let copies: Vec<FrameCopy<D>> = self.sims.iter().map(FrameCopy::of).collect();
        let drawn = self.frame;
        let (sims, renderers) = (&mut self.sims, &mut self.renderers);
        let ((results, step_s), images) = ff_grid::par::in_pool(|| {
            rayon::join(|| Self::step_sims(sims), || render_all(renderers, &copies))
        });
        self.show(images, &copies);
        self.drawn_frame = drawn;
        self.stepped(&results, step_s);
    }

    /// Draws the simulation's state if the frame shown is an earlier one
    /// ([`Viewer::advance`]); `true` if it drew.
    pub fn flush(&mut self) -> bool {
        if self.drawn_frame == self.frame {
            return false;
        }
        self.draw();
        true
    }

    /// Rebuilds every simulation under `scene` (each keeping its own method), from its
    /// current state. A scene that does not validate is refused, and nothing changes.
    fn retune(&mut self, scene: Scene) -> Result<(), String> {
        scene.validate().map_err(|p| ff_grid::problem::join(&p))?;
        let mut sims = Vec::with_capacity(self.sims.len());
        for sim in &self.sims {
            let doc = Scene { method: sim.scene().method, ..scene.clone() };
            sims.push(rebuilt(sim, &doc)?);
        }
        self.sims = sims;
        self.scene = scene;
        Ok(())
    }

    /// Applies one action; returns whether the frame changed (and a line to show, if
    /// any). `save_dir` is where `s` saves.
    pub fn apply(&mut self, action: Action, save_dir: &Path) -> (bool, Option<String>) {
        // Every action sees the state it acts on drawn.
        let flushed = self.flush();
        let (changed, note) = self.apply_drawn(action, save_dir);
        (changed || flushed, note)
    }

    fn apply_drawn(&mut self, action: Action, save_dir: &Path) -> (bool, Option<String>) {
        match action {
            Action::TogglePause => {
                self.paused = !self.paused;
                (false, None)
            }
            Action::StepOnce => {
                self.paused = true;
                self.step();
                (true, None)
            }
            Action::SwitchMethod => {
                if self.sims.len() == 2 {
                    return (false, Some("m: back to one method first (b)".into()));
                }
                let method = match self.sims[0].scene().method {
                    Method::Paper => Method::Kim2017,
                    Method::Kim2017 => Method::Paper,
                };
                let doc = Scene { method, ..self.scene.clone() };
                match rebuilt(&self.sims[0], &doc) {
                    Ok(sim) => {
                        self.sims = vec![sim];
                        self.scene.method = method;
                        (false, Some(format!("method {method}")))
                    }
                    Err(e) => (false, Some(e)),
                }
            }
            Action::ToggleBoth => {
                let result = if self.sims.len() == 2 {
                    // Back to the method the view had before.
                    let keep = METHODS.iter().position(|&m| m == self.scene.method).unwrap_or(0);
                    let sim = self.sims.swap_remove(keep);
                    self.sims = vec![sim];
                    Ok(())
                } else {
                    METHODS
                        .iter()
                        .map(|&m| rebuilt(&self.sims[0], &Scene { method: m, ..self.scene.clone() }))
                        .collect::<Result<Vec<_>, _>>()
                        .map(|sims| self.sims = sims)
                };
                match result {
                    Ok(()) => {
                        self.new_renderers();
                        self.draw();
                        (true, None)
                    }
                    Err(e) => (false, Some(e)),
                }
            }
            Action::CycleColor => {
                self.settings.color_by = next_color(self.settings.color_by);
                self.new_renderers();
                self.draw();
                (true, Some(format!("colour {}", color_name(self.settings.color_by))))
            }
            Action::Restart => {
                let mut sims = Vec::new();
                for sim in &self.sims {
                    match session::build_sim::<D>(
                        &Scene { method: sim.scene().method, ..self.scene.clone() },
                        true,
                    ) {
                        Ok(s) => sims.push(s),
                        Err(e) => return (false, Some(e.message)),
                    }
                }
                self.sims = sims;
                self.frame = 0;
                self.diverged = None;
                self.draw();
                (true, Some("restarted".into()))
            }
            Action::Save => match save_frame(save_dir, &self.image) {
                Ok(p) => (false, Some(format!("saved {}", p.display()))),
                Err(e) => (false, Some(e.message)),
            },
            Action::Phi(d) => {
                let mut scene = self.scene.clone();
                scene.chaos.phi = round_to(scene.chaos.phi + d, PHI_STEP).max(0.0);
                self.retuned(scene, "phi")
            }
            Action::KE(d) => {
                let mut scene = self.scene.clone();
                scene.emission.k_e = round_to(scene.emission.k_e + d, K_E_STEP).max(0.0);
                self.retuned(scene, "k_e")
            }
            Action::MoveSource { x, y, drag } => {
                let mut scene = self.scene.clone();
                if !self.move_source(&mut scene, x, y, drag) {
                    return (false, None);
                }
                match self.retune(scene) {
                    Ok(()) => (false, None),
                    Err(e) => (false, Some(e)),
                }
            }
            Action::Orbit { dx, dy } => self.camera_changed(|c| orbit(c, dx, dy)),
            Action::Zoom(lines) => self.camera_changed(|c| zoom(c, lines)),
        }
    }

    fn retuned(&mut self, scene: Scene, what: &str) -> (bool, Option<String>) {
        match self.retune(scene) {
            Ok(()) => {
                let v = if what == "phi" { self.scene.chaos.phi } else { self.scene.emission.k_e };
                (false, Some(format!("{what} {v:.2}")))
            }
            Err(e) => (false, Some(e)),
        }
    }

    fn camera_changed(&mut self, change: impl Fn(&mut Camera)) -> (bool, Option<String>) {
        let Some(camera) = self.camera.as_mut() else { return (false, None) };
        let before = *camera;
        change(camera);
        if camera.validate().is_err() {
            *camera = before;
            return (false, None);
        }
        self.new_renderers();
        self.draw();
        (true, None)
    }

    /// Moves the first source of `scene` (2D: its centre to the point `(x, y)` of the
    /// frame; 3D: across the floor by the drag `(x, y)`); `false` when there is none.
    fn move_source(&self, scene: &mut Scene, x: f32, y: f32, drag: bool) -> bool {
        let shape = *self.sims[0].fluid().shape();
        let Some(source) = scene.fluid.sources.first_mut() else { return false };
        use ff_fluid::SourceShape;
        let e = shape.extent3();
        match (&mut source.region, self.camera) {
            (SourceShape::Rect { centre, .. } | SourceShape::Circle { centre, .. }, _) if !drag => {
                centre[0] = (x.clamp(0.0, 1.0) * e.x).clamp(0.0, e.x);
                centre[1] = ((1.0 - y.clamp(0.0, 1.0)) * e.y).clamp(0.0, e.y);
                true
            }
            (SourceShape::Box { centre, .. } | SourceShape::Sphere { centre, .. }, Some(cam)) if drag => {
                // The camera's right and forward, flattened onto the floor.
                let (fx, fz) = (cam.target[0] - cam.position[0], cam.target[2] - cam.position[2]);
                let n = (fx * fx + fz * fz).sqrt().max(1e-6);
                let (fx, fz) = (fx / n, fz / n);
                let (rx, rz) = (-fz, fx);
                let reach = e.x.max(e.z);
                centre[0] = (centre[0] + (x * rx - y * fx) * reach).clamp(0.0, e.x);
                centre[2] = (centre[2] + (x * rz - y * fz) * reach).clamp(0.0, e.z);
                true
            }
            _ => false,
        }
    }
}

/// Draws each copy with its renderer (both at once under `b`).
fn render_all<D: Dim>(renderers: &mut [FrameRenderer], copies: &[FrameCopy<D>]) -> Vec<RgbImage> {
    match (renderers, copies) {
        ([ra, rb], [a, b]) => {
            let (ia, ib) = rayon::join(|| ra.render(&a.frame()), || rb.render(&b.frame()));
            vec![ia, ib]
        }
        (renderers, copies) => renderers.iter_mut().zip(copies).map(|(r, c)| r.render(&c.frame())).collect(),
    }
}

/// `x` rounded to a multiple of `step` (so repeated key presses stay on round values).
fn round_to(x: Real, step: Real) -> Real {
    (x / step).round() * step
}

/// A simulation of `doc` (same grid) that goes on from `sim`'s state.
fn rebuilt<D: Dim>(sim: &Simulation<D>, doc: &Scene) -> Result<Simulation<D>, String> {
    let mut next = session::build_sim::<D>(doc, true).map_err(|e| e.message)?;
    next.adopt_checkpoint(&sim.checkpoint()).map_err(|e| format!("cannot carry the state over: {e}"))?;
    Ok(next)
}

/// Turns the camera about its target: `dx` of the frame's width a half turn, `dy` up or
/// down (kept short of the poles).
fn orbit(c: &mut Camera, dx: f32, dy: f32) {
    let t = c.target;
    let v = [c.position[0] - t[0], c.position[1] - t[1], c.position[2] - t[2]];
    let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt().max(1e-6);
    let az = v[2].atan2(v[0]) - dx * std::f32::consts::PI;
    let el = ((v[1] / r).clamp(-1.0, 1.0).asin() + dy * std::f32::consts::FRAC_PI_2).clamp(-1.45, 1.45);
    c.position = [t[0] + r * el.cos() * az.cos(), t[1] + r * el.sin(), t[2] + r * el.cos() * az.sin()];
}

/// Moves the camera toward its target (positive `lines`) or away, 10% a line.
fn zoom(c: &mut Camera, lines: f32) {
    let k = 0.9f32.powf(lines).clamp(0.2, 5.0);
    for a in 0..3 {
        c.position[a] = c.target[a] + (c.position[a] - c.target[a]) * k;
    }
}

/// Saves `image` as the first free `view_NNNNN.png` in `dir`, never replacing a file
/// (the picture is written whole under a temporary name, then linked to its name, which
/// fails if the name is taken). Returns the path.
pub fn save_frame(dir: &Path, image: &RgbImage) -> CliResult<PathBuf> {
    let png = encode_png(image, false);
    let tmp = dir.join(format!(".view-{}.png.tmp", std::process::id()));
    std::fs::write(&tmp, &png).map_err(|e| CliError::io_at("cannot write", &tmp, &e))?;
    let mut result = Err(CliError::io(format!("`{}` holds view_00001.png to view_99999.png", dir.display())));
    for k in 1..=99_999u32 {
        let path = dir.join(format!("view_{k:05}.png"));
        match std::fs::hard_link(&tmp, &path) {
            Ok(()) => {
                result = Ok(path);
                break;
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(e) => {
                result = Err(CliError::io_at("cannot write", &path, &e));
                break;
            }
        }
    }
    let _ = std::fs::remove_file(&tmp);
    result
}

/// The figures the overlay shows beside the [`Status`]: the frame rate.
#[derive(Debug, Clone, Copy, Default)]
pub struct Rates {
    /// Frames shown per second, lately.
    pub fps: f64,
}

/// Draws the overlay onto `img` (the window's picture, not the saved frame): frame rate,
/// step time, live sparks and the values the keys change; under `help`, the keys; and
/// `note`, the latest message.
pub fn overlay(img: &mut RgbImage, s: &Status, rates: Rates, help: bool, note: Option<&str>) {
    let scale = (img.width() / 500).clamp(1, 3);
    let line = i64::from((font::HEIGHT + 3) * scale);
    let pad = i64::from(4 * scale);
    let mut lines = vec![
        format!("fps {:.1}  step {:.1} ms  sparks {}  frame {}", rates.fps, s.step_ms, s.live, s.frame),
        format!(
            "method {}  phi {:.2}  k_e {:.2}  colour {}",
            if s.both { "paper | kim2017".to_owned() } else { s.method.to_string() },
            s.phi,
            s.k_e,
            color_name(s.color_by)
        ),
    ];
    if let Some(d) = &s.diverged {
        lines.push(format!("diverged: r restarts. {d}"));
    } else if s.paused {
        lines.push("paused (space resumes, . steps)".into());
    }
    if let Some(n) = note {
        lines.push(n.to_owned());
    }
    if help {
        lines.push(String::new());
        lines.extend(KEYS.iter().map(|(k, what)| format!("{k:<11} {what}")));
    } else {
        lines.push("h: keys".into());
    }
    // Under `b` the labels sit in the top corners: the overlay starts below them.
    let top = if s.both { pad + line } else { pad };
    for (k, text) in lines.iter().enumerate() {
        font::draw_text(img, pad, top + k as i64 * line, text, scale, [235, 235, 235]);
    }
}

/// Scales `frame` into a `w` x `h` picture (nearest pixel, aspect kept, centred on
/// black); returns the picture and where the frame lies in it (`x, y, width, height`).
#[must_use]
pub fn fit(frame: &RgbImage, w: u32, h: u32) -> (RgbImage, [u32; 4]) {
    let (fw, fh) = (frame.width().max(1), frame.height().max(1));
    let k = (f64::from(w) / f64::from(fw)).min(f64::from(h) / f64::from(fh));
    let (dw, dh) =
        (((f64::from(fw) * k) as u32).clamp(1, w.max(1)), ((f64::from(fh) * k) as u32).clamp(1, h.max(1)));
    let (x0, y0) = ((w.saturating_sub(dw)) / 2, (h.saturating_sub(dh)) / 2);
    let mut out = RgbImage::new(w.max(1), h.max(1));
    let cols: Vec<u32> = (0..dw).map(|x| (u64::from(x) * u64::from(fw) / u64::from(dw)) as u32).collect();
    for y in 0..dh {
        let sy = (u64::from(y) * u64::from(fh) / u64::from(dh)) as u32;
        let src = &frame.as_raw()[(sy * fw * 3) as usize..][..(fw * 3) as usize];
        let row = ((y0 + y) * w.max(1) + x0) as usize * 3;
        let dst = &mut out.as_mut()[row..row + dw as usize * 3];
        for (d, &sx) in dst.chunks_exact_mut(3).zip(&cols) {
            d.copy_from_slice(&src[sx as usize * 3..sx as usize * 3 + 3]);
        }
    }
    (out, [x0, y0, dw, dh])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::run::render_now;

    fn small() -> Scene {
        let mut doc = crate::scenes::builtin("rising-flame").unwrap();
        crate::session::Overrides { size: Some(48), ..Default::default() }.apply(&mut doc);
        doc
    }

    #[test]
    fn the_frame_is_what_run_draws_for_the_same_step() {
        let doc = small();
        let settings = RenderSettings::default();
        let mut v = Viewer::<ff_sim::D2>::new(&doc, settings, true).unwrap();
        let mut sim = Simulation::<ff_sim::D2>::from_scene(doc).unwrap();
        for _ in 0..6 {
            v.step();
            sim.step().unwrap();
        }
        assert_eq!(v.image(), &render_now(&sim, settings));
        assert_eq!(v.status().frame, 6);
    }

    #[test]
    fn running_draws_each_frame_while_the_next_is_simulated() {
        let doc = small();
        let settings = RenderSettings::default();
        let mut v = Viewer::<ff_sim::D2>::new(&doc, settings, false).unwrap();
        let mut sim = Simulation::<ff_sim::D2>::from_scene(doc).unwrap();
        for _ in 0..5 {
            v.advance();
            sim.step().unwrap();
        }
        // The frame shown is frame 4, the state frame 5.
        assert_eq!(v.status().frame, 4);
        assert!(v.flush());
        assert_eq!((v.status().frame, v.status().live), (5, sim.sparks().len()));
        assert_eq!(v.image(), &render_now(&sim, settings));
        assert!(!v.flush(), "nothing left to draw");
        v.advance();
        v.apply(Action::TogglePause, &std::env::temp_dir());
        sim.step().unwrap();
        assert_eq!(v.image(), &render_now(&sim, settings), "pausing shows the state itself");
    }

    #[test]
    fn keys_change_the_values_and_the_state_carries_over() {
        let doc = small();
        let dir = std::env::temp_dir();
        let mut v = Viewer::<ff_sim::D2>::new(&doc, RenderSettings::default(), true).unwrap();
        for _ in 0..8 {
            v.step();
        }
        let live = v.status().live;
        assert!(live > 0, "sparks after 8 steps");
        v.apply(Action::SwitchMethod, &dir);
        assert_eq!((v.status().method, v.status().live, v.status().frame), (Method::Kim2017, live, 8));
        v.apply(Action::Phi(PHI_STEP), &dir);
        assert!((v.status().phi - 0.30).abs() < 1e-6);
        for _ in 0..10 {
            v.apply(Action::Phi(-PHI_STEP), &dir);
        }
        assert_eq!(v.status().phi, 0.0, "phi stops at 0");
        v.apply(Action::KE(K_E_STEP), &dir);
        assert!((v.status().k_e - 0.7).abs() < 1e-6);
        let before = v.image().clone();
        v.apply(Action::CycleColor, &dir);
        assert_eq!(v.status().color_by, ColorBy::Kind);
        assert_ne!(v.image(), &before);
        v.apply(Action::ToggleBoth, &dir);
        assert!(v.status().both);
        assert_eq!(v.image().width(), 2 * before.width());
        v.step();
        v.apply(Action::ToggleBoth, &dir);
        assert_eq!((v.status().both, v.status().method, v.status().frame), (false, Method::Kim2017, 9));
        v.apply(Action::Restart, &dir);
        assert_eq!((v.status().frame, v.status().live), (0, 0));
    }

    #[test]
    fn dragging_moves_the_source() {
        let doc = small();
        let mut v = Viewer::<ff_sim::D2>::new(&doc, RenderSettings::default(), true).unwrap();
        v.apply(Action::MoveSource { x: 0.25, y: 0.5, drag: false }, &std::env::temp_dir());
        match v.scene.fluid.sources[0].region {
            ff_fluid::SourceShape::Rect { centre, .. } => {
                assert!(
                    (centre[0] - 0.25).abs() < 1e-6
                        && (centre[1] - 0.5 * doc.fluid.ny as f32 / 48.0).abs() < 1e-4
                )
            }
            other => panic!("rect expected, got {other:?}"),
        }
    }

    #[test]
    fn saving_never_replaces_a_file() {
        let dir = std::env::temp_dir().join(format!("ff-view-save-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("view_00001.png"), b"mine").unwrap();
        let img = RgbImage::from_pixel(4, 3, image::Rgb([200, 80, 10]));
        let p = save_frame(&dir, &img).unwrap();
        assert_eq!(p, dir.join("view_00002.png"));
        assert_eq!(std::fs::read(dir.join("view_00001.png")).unwrap(), b"mine");
        assert_eq!(image::open(&p).unwrap().to_rgb8(), img);
        assert_eq!(save_frame(&dir, &img).unwrap(), dir.join("view_00003.png"));
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 3, "no temporary file left");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn fitting_keeps_the_aspect() {
        let img = RgbImage::from_pixel(10, 5, image::Rgb([9, 9, 9]));
        let (out, r) = fit(&img, 40, 40);
        assert_eq!(r, [0, 10, 40, 20]);
        assert_eq!(out.get_pixel(0, 0).0, [0, 0, 0]);
        assert_eq!(out.get_pixel(20, 20).0, [9, 9, 9]);
    }
}
