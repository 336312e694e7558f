//! The renderer of a run's frames, whichever the dimension: the flat 2D renderer
//! ([`Renderer`]) or the perspective, ray-marched 3D one.

use ff_export::exr::Layers;
use ff_grid::{Dim, Field, GridShape, Real};
use ff_sim::{Camera, Simulation};
use image::RgbImage;

use crate::render::{FrameInput, RenderSettings, Renderer, SparkView};
use crate::render3d::{FrameInput3, Renderer3};

/// Draws the frames of one simulation; keeps its buffers between frames.
#[derive(Debug)]
pub enum FrameRenderer {
    /// A 2D grid: the flame's temperature as an image, sparks as streaks on it.
    Flat(Box<Renderer>),
    /// A 3D grid: the flame ray-marched through a perspective camera, sparks as streaks
    /// in depth.
    Volume(Box<Renderer3>),
}

impl FrameRenderer {
    /// The renderer of `shape` (2D: flat; 3D: through `camera`, or a framing of the
    /// domain when the scene has none).
    #[must_use]
    pub fn new(shape: GridShape, camera: Option<Camera>, settings: RenderSettings) -> Self {
        if shape.is_3d() {
            let e = shape.extent3();
            let camera = camera.unwrap_or_else(|| Camera::framing([e.x, e.y, e.z]));
            return FrameRenderer::Volume(Box::new(Renderer3::new(shape, camera, settings)));
        }
        FrameRenderer::Flat(Box::new(Renderer::new(shape, settings)))
    }

    /// The renderer of `sim`'s frames.
    #[must_use]
    pub fn of<D: Dim>(sim: &Simulation<D>, settings: RenderSettings) -> Self {
        Self::new(*sim.fluid().shape(), sim.scene().camera, settings)
    }

    /// Frame width and height in pixels.
    #[must_use]
    pub fn size(&self) -> (u32, u32) {
        match self {
            FrameRenderer::Flat(r) => r.size(),
            FrameRenderer::Volume(r) => r.size(),
        }
    }

    /// The settings.
    #[must_use]
    pub fn settings(&self) -> &RenderSettings {
        match self {
            FrameRenderer::Flat(r) => r.settings(),
            FrameRenderer::Volume(r) => r.settings(),
        }
    }

    /// Renders one frame of the flame `temperature` and the `sparks`.
    pub fn render<D: Dim>(&mut self, frame: &Frame<'_, D>) -> RgbImage {
        self.draw(frame, None)
    }

    /// Renders one frame, and in the same pass its linear layers for the OpenEXR frames
    /// into `layers` (resized to the frame, its memory kept from frame to frame): 2D
    /// frames fill the flame and sparks layers, 3D frames also the flame's opacity and
    /// the depth ([`Renderer::render_with_layers`], [`Renderer3::render_with_layers`]).
    /// The image is the same bits as [`FrameRenderer::render`]'s.
    ///
    /// ```
    /// use ff_export::exr::{Layers, frame_exr};
    /// use fireflake::frames::{Frame, FrameRenderer};
    /// use fireflake::render::RenderSettings;
    ///
    /// let mut scene = ff_sim::Scene::default();
    /// scene.fluid.nx = 24;
    /// scene.fluid.ny = 24;
    /// let mut sim = ff_sim::Simulation::<ff_grid::D2>::new(scene).unwrap();
    /// for _ in 0..5 {
    ///     sim.step().unwrap();
    /// }
    /// let mut renderer = FrameRenderer::of(&sim, RenderSettings::default());
    /// let mut layers = Layers::default();
    /// let img = renderer.render_with_layers(&Frame::of(&sim), &mut layers);
    /// assert_eq!(img, renderer.render(&Frame::of(&sim)));
    /// assert_eq!((layers.width as u32, layers.height as u32), img.dimensions());
    /// assert!(layers.depth.is_none(), "2D frames have no depth");
    /// let exr = frame_exr(&layers).unwrap();
    /// assert!(exr.len() > 100);
    /// ```
    pub fn render_with_layers<D: Dim>(&mut self, frame: &Frame<'_, D>, layers: &mut Layers) -> RgbImage {
        self.draw(frame, Some(layers))
    }

    fn draw<D: Dim>(&mut self, frame: &Frame<'_, D>, layers: Option<&mut Layers>) -> RgbImage {
        match self {
            FrameRenderer::Flat(r) => {
                let sparks = frame.sparks.as_2d().unwrap_or(SparkView {
                    positions: &[],
                    velocities: &[],
                    radii: &[],
                    temperatures: &[],
                    kinds: &[],
                    ages: &[],
                    ember: None,
                });
                let input = FrameInput {
                    temperature: frame.temperature,
                    sparks,
                    t_max: frame.t_max,
                    dt: frame.dt,
                    max_age: frame.max_age,
                };
                match layers {
                    Some(layers) => r.render_with_layers(&input, layers),
                    None => r.render(&input),
                }
            }
            FrameRenderer::Volume(r) => {
                let sparks = frame.sparks.as_3d();
                let input = match sparks {
                    Some(s) => FrameInput3 {
                        temperature: frame.temperature,
                        positions: s.positions,
                        velocities: s.velocities,
                        radii: s.radii,
                        temperatures: s.temperatures,
                        kinds: s.kinds,
                        ages: s.ages,
                        ember: s.ember,
                        t_max: frame.t_max,
                        dt: frame.dt,
                        max_age: frame.max_age,
                    },
                    None => FrameInput3::flame_only(frame.temperature, frame.t_max),
                };
                match layers {
                    Some(layers) => r.render_with_layers(&input, layers),
                    None => r.render(&input),
                }
            }
        }
    }
}

/// A copy of what a frame of a simulation shows (its flame's temperature and its
/// sparks), so that the simulation can go on while the frame is drawn (`run` and `view`
/// draw frame k while they simulate frame k + 1).
#[derive(Debug, Clone)]
pub struct FrameCopy<D: Dim> {
    temperature: Field,
    sparks: ff_forces::SparkSet<D>,
    t_max: Real,
    dt: Real,
    max_age: Real,
}

impl<D: Dim> FrameCopy<D> {
    /// What a frame of `sim` shows now, copied.
    #[must_use]
    pub fn of(sim: &Simulation<D>) -> Self {
        let frame = Frame::of(sim);
        Self {
            temperature: frame.temperature.clone(),
            sparks: sim.sparks().clone(),
            t_max: frame.t_max,
            dt: frame.dt,
            max_age: frame.max_age,
        }
    }

    /// The frame this copy shows.
    #[must_use]
    pub fn frame(&self) -> Frame<'_, D> {
        Frame {
            temperature: &self.temperature,
            sparks: SparkView::of(&self.sparks),
            t_max: self.t_max,
            dt: self.dt,
            max_age: self.max_age,
        }
    }

    /// Live sparks in the frame.
    #[must_use]
    pub fn live(&self) -> usize {
        self.sparks.len()
    }
}

/// What a frame shows, in either dimension.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a, D> {
    /// The flame's temperature (cell centres).
    pub temperature: &'a Field,
    /// The live sparks.
    pub sparks: SparkView<'a, D>,
    /// Grid temperature drawn as the hottest colour (`sparks.t_max`).
    pub t_max: Real,
    /// The step (seconds), for the streak length.
    pub dt: Real,
    /// `sparks.max_age`, for the fade-out.
    pub max_age: Real,
}

impl<'a, D: Dim> Frame<'a, D> {
    /// What a frame of `sim` shows now.
    #[must_use]
    pub fn of(sim: &'a Simulation<D>) -> Self {
        let scene = sim.scene();
        Self {
            temperature: sim.fluid().temperature(),
            sparks: SparkView::of(sim.sparks()),
            t_max: scene.sparks.t_max,
            dt: scene.fluid.dt,
            max_age: scene.sparks.max_age,
        }
    }
}
