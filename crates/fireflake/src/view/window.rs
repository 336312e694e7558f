//! The window of `fireflake view`: winit for the window and its input, softbuffer to put
//! the CPU-drawn picture on the screen (X11 or Wayland, no GPU).
//!
//! The simulation runs on a worker thread that owns the [`Viewer`]: it takes the
//! actions in the order they came, steps while running, and hands each frame it draws to
//! the window (at most one frame ahead of it). The window's thread only turns input into
//! actions and frames into pixels, so input is answered within one frame however long a
//! step takes, and closing the window mid-step ends the program at once.

use std::num::NonZeroU32;
use std::path::PathBuf;
use std::rc::Rc;
use std::sync::mpsc::{self, Receiver, Sender, SyncSender, TryRecvError};
use std::time::{Duration, Instant};

use ff_sim::{D2, D3, Dim, Scene};
use image::RgbImage;
use winit::application::ApplicationHandler;
use winit::dpi::{PhysicalPosition, PhysicalSize};
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, EventLoop, EventLoopProxy};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};

use super::{
    Action, K_E_STEP, NO_DISPLAY, PHI_STEP, Rates, Status, ViewPlan, Viewer, display_named, fit, overlay,
};
use crate::error::{CliError, CliResult};
use crate::render::RenderSettings;

/// The tallest window opened (pixels); a small frame is shown at a whole multiple of its
/// size up to this.
const MAX_START_HEIGHT: u32 = 800;
/// How long a message stays in the overlay.
const NOTE_SECS: f64 = 3.0;

/// A frame from the worker: the clean picture and the figures.
struct Shown {
    image: RgbImage,
    status: Status,
    note: Option<String>,
    /// Whether a step made this frame.
    stepped: bool,
}

/// Runs the view: exit 0 when the window is closed (or after `--quit-after` frames), 4
/// when no window can be opened.
pub(super) fn run(plan: &ViewPlan) -> CliResult<()> {
    if !display_named() {
        return Err(CliError::io(NO_DISPLAY));
    }
    // A display server that refuses the connection, or lacks what the window needs, can
    // make the window library panic: that is the same "no display" for the user.
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| run_window(plan)));
    std::panic::set_hook(previous);
    match result {
        Ok(r) => r,
        Err(panic) => {
            let why = panic
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "the window system failed".into());
            Err(CliError::io(format!("{NO_DISPLAY} ({why})")))
        }
    }
}

fn run_window(plan: &ViewPlan) -> CliResult<()> {
    let event_loop = EventLoop::<()>::with_user_event()
        .build()
        .map_err(|e| CliError::io(format!("{NO_DISPLAY} ({e})")))?;
    let (actions, action_rx) = mpsc::channel();
    let (frame_tx, frames) = mpsc::sync_channel(1);
    let (ready_tx, ready) = mpsc::channel();
    let proxy = event_loop.create_proxy();
    let doc = plan.scene.doc.clone();
    let (settings, paused, dir, quiet) = (plan.render, plan.paused, plan.save_dir.clone(), plan.quiet);
    let worker = std::thread::Builder::new().name("view-sim".into()).spawn(move || {
        let job = Job { settings, paused, dir, quiet, actions: action_rx, frames: frame_tx, proxy };
        if doc.dim() == 3 { job.run::<D3>(&doc, &ready_tx) } else { job.run::<D2>(&doc, &ready_tx) }
    });
    worker.map_err(|e| CliError::io(format!("cannot start the simulation thread: {e}")))?;
    // The first frame, or why the scene cannot be simulated (exit 3, as `run`).
    let first: Shown = ready.recv().map_err(|_| CliError::io("the simulation thread stopped"))??;
    let mut app = App::new(plan, first, actions, frames);
    event_loop.run_app(&mut app).map_err(|e| CliError::io(format!("the window failed: {e}")))?;
    if let Some(e) = app.error {
        return Err(e);
    }
    if plan.quit_after.is_some() {
        let secs = app.last_frame.duration_since(app.opened).as_secs_f64().max(1e-9);
        let n = app.frames_shown;
        println!(
            "frames {n}, mean fps {:.1}, mean step ms {:.2}",
            n as f64 / secs,
            app.step_ms_sum / n.max(1) as f64
        );
    }
    Ok(())
}

/// The worker's side: the viewer and the two channels.
struct Job {
    settings: RenderSettings,
    paused: bool,
    dir: PathBuf,
    quiet: bool,
    actions: Receiver<Action>,
    frames: SyncSender<Shown>,
    proxy: EventLoopProxy<()>,
}

impl Job {
    fn run<D: Dim>(self, doc: &Scene, ready: &Sender<CliResult<Shown>>) {
        let mut viewer = match Viewer::<D>::new(doc, self.settings, self.paused) {
            Ok(v) => v,
            Err(e) => {
                let _ = ready.send(Err(e));
                return;
            }
        };
        let first =
            Shown { image: viewer.image().clone(), status: viewer.status(), note: None, stepped: false };
        if ready.send(Ok(first)).is_err() {
            return;
        }
        loop {
            let mut batch = Vec::new();
            if viewer.running() {
                loop {
                    match self.actions.try_recv() {
                        Ok(a) => batch.push(a),
                        Err(TryRecvError::Empty) => break,
                        Err(TryRecvError::Disconnected) => return,
                    }
                }
            } else {
                match self.actions.recv() {
                    Ok(a) => batch.push(a),
                    Err(_) => return,
                }
                batch.extend(self.actions.try_iter());
            }
            coalesce(&mut batch);
            let had_actions = !batch.is_empty();
            let mut note = None;
            for a in batch {
                let (_, n) = viewer.apply(a, &self.dir);
                if let Some(n) = n {
                    if !self.quiet && n.starts_with("saved ") {
                        eprintln!("fireflake view: {n}");
                    }
                    note = Some(n);
                }
                // Each single step is a frame of its own (and counts as one).
                if a == Action::StepOnce && !self.send(&viewer, note.take(), true) {
                    return;
                }
            }
            if viewer.running() {
                viewer.advance();
                if !self.send(&viewer, note, true) {
                    return;
                }
            } else if had_actions && !self.send(&viewer, note, false) {
                return;
            }
        }
    }

    /// Hands the frame to the window (waiting while it still has the previous one);
    /// `false` once the window is gone.
    fn send<D: Dim>(&self, viewer: &Viewer<D>, note: Option<String>, stepped: bool) -> bool {
        let shown = Shown { image: viewer.image().clone(), status: viewer.status(), note, stepped };
        self.frames.send(shown).is_ok() && self.proxy.send_event(()).is_ok()
    }
}

/// Merges runs of source moves (2D: the last point; 3D: the drags added up), orbits and
/// zooms, so a fast mouse costs one rebuild or redraw a frame.
fn coalesce(batch: &mut Vec<Action>) {
    let mut out: Vec<Action> = Vec::with_capacity(batch.len());
    for a in batch.drain(..) {
        match (out.last_mut(), a) {
            (
                Some(Action::MoveSource { x, y, drag: true }),
                Action::MoveSource { x: x2, y: y2, drag: true },
            ) => {
                *x += x2;
                *y += y2;
            }
            (Some(last @ Action::MoveSource { drag: false, .. }), Action::MoveSource { drag: false, .. }) => {
                *last = a;
            }
            (Some(Action::Orbit { dx, dy }), Action::Orbit { dx: x2, dy: y2 }) => {
                *dx += x2;
                *dy += y2;
            }
            (Some(Action::Zoom(z)), Action::Zoom(z2)) => *z += z2,
            _ => out.push(a),
        }
    }
    *batch = out;
}

/// The window's side.
struct App {
    title: String,
    start_size: PhysicalSize<u32>,
    window: Option<Rc<Window>>,
    surface: Option<softbuffer::Surface<Rc<Window>, Rc<Window>>>,
    actions: Sender<Action>,
    frames: Receiver<Shown>,
    shown: Shown,
    help: bool,
    note: Option<(String, Instant)>,
    /// Where the frame lies in the window: `x, y, width, height`.
    placed: [u32; 4],
    cursor: Option<PhysicalPosition<f64>>,
    left: bool,
    right: bool,
    three_d: bool,
    quit_after: Option<u64>,
    /// Stepped frames shown, and the sum of their step times.
    frames_shown: u64,
    step_ms_sum: f64,
    opened: Instant,
    last_frame: Instant,
    recent: std::collections::VecDeque<Instant>,
    error: Option<CliError>,
}

impl App {
    fn new(plan: &ViewPlan, first: Shown, actions: Sender<Action>, frames: Receiver<Shown>) -> Self {
        let (w, h) = first.image.dimensions();
        let zoom = (MAX_START_HEIGHT / h.max(1)).clamp(1, 4);
        let now = Instant::now();
        Self {
            title: format!("fireflake view: {}", plan.scene.doc.name),
            start_size: PhysicalSize::new(w * zoom, h * zoom),
            window: None,
            surface: None,
            actions,
            frames,
            shown: first,
            help: false,
            note: None,
            placed: [0, 0, w, h],
            cursor: None,
            left: false,
            right: false,
            three_d: plan.scene.doc.dim() == 3,
            quit_after: plan.quit_after,
            frames_shown: 0,
            step_ms_sum: 0.0,
            opened: now,
            last_frame: now,
            recent: std::collections::VecDeque::new(),
            error: None,
        }
    }

    fn send(&self, a: Action) {
        let _ = self.actions.send(a);
    }

    /// Frames shown in the last second.
    fn fps(&self) -> f64 {
        match (self.recent.front(), self.recent.back()) {
            (Some(a), Some(b)) if self.recent.len() > 1 => {
                (self.recent.len() - 1) as f64 / b.duration_since(*a).as_secs_f64().max(1e-9)
            }
            _ => 0.0,
        }
    }

    fn present(&mut self) {
        let Some(size) = self.window.as_ref().map(|w| w.inner_size()) else { return };
        let (Some(w), Some(h)) = (NonZeroU32::new(size.width), NonZeroU32::new(size.height)) else { return };
        let (mut picture, placed) = fit(&self.shown.image, w.get(), h.get());
        self.placed = placed;
        let note = self
            .note
            .as_ref()
            .filter(|(_, t)| t.elapsed().as_secs_f64() < NOTE_SECS)
            .map(|(n, _)| n.as_str());
        let rates = Rates { fps: self.fps() };
        overlay(&mut picture, &self.shown.status, rates, self.help, note);
        let Some(surface) = self.surface.as_mut() else { return };
        let result = surface.resize(w, h).and_then(|()| {
            let mut buffer = surface.buffer_mut()?;
            for (dst, p) in buffer.iter_mut().zip(picture.pixels()) {
                *dst = (u32::from(p.0[0]) << 16) | (u32::from(p.0[1]) << 8) | u32::from(p.0[2]);
            }
            buffer.present()
        });
        if let Err(e) = result {
            self.error = Some(CliError::io(format!("cannot draw into the window: {e}")));
        }
    }

    /// The cursor as fractions of the frame (`x, y` from its top-left corner; under `b`,
    /// of the panel it is over), and the frame's size in window pixels.
    fn in_frame(&self, p: PhysicalPosition<f64>) -> ([f32; 2], [f32; 2]) {
        let [x0, y0, w, h] = self.placed.map(|v| v as f32);
        let panels = if self.shown.status.both { 2.0 } else { 1.0 };
        let fx = ((p.x as f32 - x0) / w.max(1.0) * panels).rem_euclid(1.0);
        let fy = (p.y as f32 - y0) / h.max(1.0);
        ([fx, fy], [w / panels, h])
    }

    fn key(&mut self, event_loop: &ActiveEventLoop, key: &Key, repeat: bool) {
        let action = match key {
            Key::Named(NamedKey::Space) if !repeat => Some(Action::TogglePause),
            Key::Named(NamedKey::Escape) => {
                event_loop.exit();
                None
            }
            Key::Character(c) => match c.as_str() {
                "." => Some(Action::StepOnce),
                "m" | "M" if !repeat => Some(Action::SwitchMethod),
                "b" | "B" if !repeat => Some(Action::ToggleBoth),
                "c" | "C" if !repeat => Some(Action::CycleColor),
                "r" | "R" if !repeat => Some(Action::Restart),
                "s" | "S" if !repeat => Some(Action::Save),
                "+" | "=" => Some(Action::Phi(PHI_STEP)),
                "-" | "_" => Some(Action::Phi(-PHI_STEP)),
                "[" | "{" => Some(Action::KE(-K_E_STEP)),
                "]" | "}" => Some(Action::KE(K_E_STEP)),
                "h" | "H" if !repeat => {
                    self.help = !self.help;
                    self.present();
                    None
                }
                "q" | "Q" => {
                    event_loop.exit();
                    None
                }
                _ => None,
            },
            _ => None,
        };
        if let Some(a) = action {
            self.send(a);
        }
    }

    fn moved(&mut self, p: PhysicalPosition<f64>) {
        let before = self.cursor.replace(p);
        let ([fx, fy], [w, h]) = self.in_frame(p);
        if self.left && !self.three_d {
            self.send(Action::MoveSource { x: fx, y: fy, drag: false });
        }
        let Some(b) = before else { return };
        let (dx, dy) = ((p.x - b.x) as f32 / w.max(1.0), (p.y - b.y) as f32 / h.max(1.0));
        if self.left && self.three_d {
            self.send(Action::MoveSource { x: dx, y: dy, drag: true });
        }
        if self.right && self.three_d {
            self.send(Action::Orbit { dx, dy });
        }
    }

    /// Takes the frames the worker has drawn and shows the newest.
    fn take_frames(&mut self, event_loop: &ActiveEventLoop) {
        // Once `--quit-after` is reached the loop is closing, but the worker's next
        // frame can still wake it: it is not shown, nor counted.
        if self.quit_after.is_some_and(|n| self.frames_shown >= n) {
            return;
        }
        while let Ok(shown) = self.frames.try_recv() {
            let now = Instant::now();
            if shown.stepped {
                self.frames_shown += 1;
                self.step_ms_sum += shown.status.step_ms;
                self.last_frame = now;
                self.recent.push_back(now);
                while self.recent.front().is_some_and(|t| now.duration_since(*t) > Duration::from_secs(1)) {
                    self.recent.pop_front();
                }
            }
            if let Some(n) = &shown.note {
                self.note = Some((n.clone(), now));
            }
            self.shown = shown;
            self.present();
            if self.quit_after.is_some_and(|n| self.frames_shown >= n) {
                event_loop.exit();
                return;
            }
        }
    }
}

impl ApplicationHandler<()> for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.window.is_some() {
            return;
        }
        let attributes =
            Window::default_attributes().with_title(self.title.clone()).with_inner_size(self.start_size);
        let made = event_loop.create_window(attributes).map_err(|e| e.to_string()).and_then(|w| {
            let w = Rc::new(w);
            let context = softbuffer::Context::new(w.clone()).map_err(|e| e.to_string())?;
            let surface = softbuffer::Surface::new(&context, w.clone()).map_err(|e| e.to_string())?;
            Ok((w, surface))
        });
        match made {
            Ok((w, surface)) => {
                self.window = Some(w);
                self.surface = Some(surface);
                self.opened = Instant::now();
                self.last_frame = self.opened;
                self.present();
            }
            Err(e) => {
                self.error = Some(CliError::io(format!("{NO_DISPLAY} (cannot open a window: {e})")));
                event_loop.exit();
            }
        }
    }

    fn user_event(&mut self, event_loop: &ActiveEventLoop, (): ()) {
        self.take_frames(event_loop);
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        match event {
            WindowEvent::CloseRequested | WindowEvent::Destroyed => event_loop.exit(),
            WindowEvent::RedrawRequested => self.present(),
            WindowEvent::Resized(_) => {
                if let Some(w) = &self.window {
                    w.request_redraw();
                }
            }
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed => {
                self.key(event_loop, &event.logical_key, event.repeat);
            }
            WindowEvent::CursorMoved { position, .. } => self.moved(position),
            WindowEvent::CursorLeft { .. } => self.cursor = None,
            WindowEvent::MouseInput { state, button, .. } => {
                let down = state == ElementState::Pressed;
                match button {
                    MouseButton::Left => {
                        self.left = down;
                        if down
                            && !self.three_d
                            && let Some(p) = self.cursor
                        {
                            let ([x, y], _) = self.in_frame(p);
                            self.send(Action::MoveSource { x, y, drag: false });
                        }
                    }
                    MouseButton::Right => self.right = down,
                    _ => {}
                }
            }
            WindowEvent::MouseWheel { delta, .. } if self.three_d => {
                let lines = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => (p.y / 40.0) as f32,
                };
                self.send(Action::Zoom(lines));
            }
            _ => {}
        }
        if self.error.is_some() {
            event_loop.exit();
        }
    }
}
