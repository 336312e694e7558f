//! Checkpoints of `fireflake run` (`--checkpoint-every`, Ctrl-C) and `run --resume`.
//!
//! `DIR/checkpoint.ffc` holds what the run needs to go on as if it had never stopped:
//! the resolved scene (TOML, with its fingerprint), the run's options (frames, rendering,
//! exports), the frames done with their statistics, and the simulation's own checkpoint
//! ([`ff_sim::Simulation::checkpoint`]: fields, sparks, emitter memory, counters; every
//! random draw is keyed by seed, spark id and step, so there is no generator state
//! beyond the step counter). It is replaced atomically (temporary file, flush to disk,
//! rename), so the folder always holds one whole checkpoint.
//!
//! Layout: the magic `FFRUNCK\0`, a `u32` format version, a length-prefixed JSON header
//! ([`RunState`]), the length-prefixed simulation checkpoint, and an FNV-1a 64 checksum
//! of everything before it.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use ff_sim::checkpoint::fnv1a;
use serde::{Deserialize, Serialize};

use crate::error::{CliError, CliResult};
use crate::render::RenderSettings;
use crate::session::{FrameStats, Totals};

/// The checkpoint's file name in the run's folder.
pub const CHECKPOINT_FILE: &str = "checkpoint.ffc";
const MAGIC: &[u8; 8] = b"FFRUNCK\0";
/// The run checkpoint format this build writes and reads. Format 2: the per-frame metrics
/// in the header and the simulation checkpoint (its format 2) carry the Fig. 3 cool spread.
const FORMAT: u32 = 2;

/// The run-level part of a checkpoint.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunState {
    /// The fireflake version that wrote it.
    pub version: String,
    /// Frames done (the checkpoint is the state after this frame).
    pub frame: usize,
    /// Frames the run was started with.
    pub frames_requested: usize,
    /// The resolved scene as TOML (command-line overrides applied).
    pub scene_toml: String,
    /// Where the scene came from, as errors show it.
    pub scene_source: String,
    /// [`ff_sim::Scene::fingerprint`] of the scene, to check the TOML reads back exactly.
    pub scene_fingerprint: u64,
    /// Rendering settings; `None` when the run draws no frames.
    pub render: Option<RenderSettings>,
    /// `--export` and `--no-png` (flattened: older checkpoints' `particles` and `fields`
    /// read back as they were, the rest as their defaults).
    #[serde(flatten)]
    pub outputs: crate::run::Outputs,
    /// `--gif`.
    pub gif: bool,
    /// `--checkpoint-every`.
    pub checkpoint_every: Option<usize>,
    /// The statistics of frames `1..=frame`.
    pub frames: Vec<FrameStats>,
    /// Timings of the run so far.
    pub totals: Totals,
}

/// The bytes of a checkpoint file.
pub fn encode(state: &RunState, sim: &[u8]) -> CliResult<Vec<u8>> {
    let json =
        serde_json::to_vec(state).map_err(|e| CliError::io(format!("cannot format the checkpoint: {e}")))?;
    let mut out = Vec::with_capacity(json.len() + sim.len() + 40);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT.to_le_bytes());
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(&json);
    out.extend_from_slice(&(sim.len() as u64).to_le_bytes());
    out.extend_from_slice(sim);
    let sum = fnv1a(&out);
    out.extend_from_slice(&sum.to_le_bytes());
    Ok(out)
}

/// Splits a checkpoint file into its run state and the simulation's checkpoint; the
/// error says what is wrong with it.
pub fn decode(bytes: &[u8]) -> Result<(RunState, &[u8]), String> {
    if bytes.len() < 12 || &bytes[..8] != MAGIC {
        return Err("not a fireflake run checkpoint".into());
    }
    let format = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
    if format != FORMAT {
        return Err(format!(
            "made by another version of fireflake (checkpoint format {format}; this build reads \
             format {FORMAT}): run again without --resume"
        ));
    }
    if bytes.len() < 12 + 8 + 8 + 8 {
        return Err("truncated".into());
    }
    let (body, sum) = bytes.split_at(bytes.len() - 8);
    if fnv1a(body) != u64::from_le_bytes(sum.try_into().unwrap_or([0; 8])) {
        return Err("damaged: checksum mismatch (truncated or changed on disk)".into());
    }
    let mut at = 12;
    let mut section = |what: &str| -> Result<&[u8], String> {
        let len = body
            .get(at..at + 8)
            .and_then(|b| b.try_into().ok())
            .map(u64::from_le_bytes)
            .ok_or_else(|| format!("damaged: ends before the {what}"))?;
        let start = at + 8;
        let end = usize::try_from(len)
            .ok()
            .and_then(|l| start.checked_add(l))
            .filter(|&e| e <= body.len())
            .ok_or_else(|| format!("damaged: the {what} runs past the end"))?;
        at = end;
        Ok(&body[start..end])
    };
    let json = section("run header")?;
    let sim = section("simulation state")?;
    if at != body.len() {
        return Err("damaged: unexpected bytes at the end".into());
    }
    let state: RunState =
        serde_json::from_slice(json).map_err(|e| format!("damaged: the run header does not read: {e}"))?;
    Ok((state, sim))
}

/// The error of a folder without a checkpoint (exit 4).
#[must_use]
pub fn no_checkpoint(dir: &Path) -> CliError {
    CliError::io(format!(
        "`{}` holds no checkpoint ({CHECKPOINT_FILE}); a run writes one with --checkpoint-every K \
         and when it is interrupted",
        dir.display()
    ))
}

/// Reads `dir`'s checkpoint: exit 4 when there is none or it is damaged.
pub fn read(dir: &Path) -> CliResult<(RunState, Vec<u8>)> {
    let path = dir.join(CHECKPOINT_FILE);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(no_checkpoint(dir)),
        Err(e) => return Err(CliError::io_at("cannot read checkpoint", &path, &e)),
    };
    let (state, sim) = decode(&bytes).map_err(|e| CliError::io(format!("`{}`: {e}", path.display())))?;
    let sim = sim.to_vec();
    Ok((state, sim))
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);
static QUIET: AtomicBool = AtomicBool::new(false);

/// Installs the Ctrl-C (SIGINT) handler: the first press asks the run to stop after the
/// current frame (and says so on stderr unless `quiet`); a second press exits at once
/// (exit 130; every file written so far is whole, since files are renamed into place only
/// when complete).
pub fn install_interrupt_handler(quiet: bool) {
    QUIET.store(quiet, Ordering::SeqCst);
    let _ = ctrlc::set_handler(|| {
        if INTERRUPTED.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        if !QUIET.load(Ordering::SeqCst) {
            eprintln!("\nfireflake: stopping after this frame (Ctrl-C again to stop now)");
        }
    });
}

/// Whether Ctrl-C was pressed.
#[must_use]
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}
