//! Rollouts a person can watch: `sdkre play DIR --gif OUT.gif` runs one episode of a trained
//! policy with deterministic actions and draws it from a camera at a fixed angle, using the
//! task's own collider shapes (`sdkre_tasks::scene`), into an animated GIF.
//!
//! The camera's distance is set by the first frame (the scene's extent around the task's focus).
//! For a robot that walks away (`Scene::follow`), the camera keeps its angle and distance and
//! follows the focus over a checkered floor, so the squares passing by show the speed; otherwise
//! it stays where the first frame put it.

mod raster;

pub use raster::shades;

use std::path::Path;

use serde::Serialize;

use crate::trainer::{Policy, TrainError};
use raster::{Camera, Frame};
use sdkre_tasks::{Done, StepResult};

/// How a GIF is made.
#[derive(Clone, Debug)]
pub struct GifOptions {
    /// Frame width, pixels.
    pub width: u16,
    /// Frame height, pixels.
    pub height: u16,
    /// Draw every this many control steps (0: as many as make about 25 frames per second).
    pub every: usize,
    /// Most frames to draw (the episode may end first).
    pub max_frames: usize,
    /// Seed of the episode's initial state.
    pub seed: u64,
}

impl Default for GifOptions {
    fn default() -> GifOptions {
        GifOptions {
            width: 480,
            height: 360,
            every: 0,
            max_frames: 300,
            seed: 1,
        }
    }
}

/// What a GIF shows.
#[derive(Clone, Debug, Serialize)]
pub struct GifReport {
    /// Frames written.
    pub frames: usize,
    /// Control steps between frames.
    pub every: usize,
    /// Delay of each frame, 1/100 s.
    pub delay_cs: u16,
    /// Control steps run.
    pub steps: usize,
    /// How the episode ended: `terminated`, `truncated`, or `frames` (the frame limit came
    /// first).
    pub ended: String,
    /// Bytes written.
    pub bytes: u64,
}

/// Why a GIF could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// Running the policy failed.
    #[error("{0}")]
    Train(#[from] TrainError),
    /// Bad options.
    #[error("{0}")]
    Options(String),
    /// Writing the file failed.
    #[error("{0}")]
    Io(String),
}

impl RenderError {
    /// The short category for `error[CATEGORY]` lines.
    pub fn category(&self) -> &'static str {
        match self {
            RenderError::Train(e) => e.category(),
            RenderError::Options(_) => "usage",
            RenderError::Io(_) => "io",
        }
    }
}

/// A floor square's side for a scene of this extent, m: 0.25, 0.5, 1 or 2.
fn cell_for(radius: f32) -> f32 {
    [0.25, 0.5, 1.0, 2.0]
        .into_iter()
        .find(|c| *c >= radius / 2.0)
        .unwrap_or(2.0)
}

/// Runs one episode of `policy` and writes it to `out` as an animated GIF (atomically).
pub fn gif(policy: &Policy, out: &Path, opts: &GifOptions) -> Result<GifReport, RenderError> {
    if opts.width < 16 || opts.height < 16 || opts.max_frames == 0 {
        return Err(RenderError::Options(
            "a GIF needs at least 16 x 16 pixels and one frame".into(),
        ));
    }
    let def = sdkre_tasks::resolve(&policy.task).map_err(TrainError::from)?;
    if def.is_gym() {
        return Err(RenderError::Options(format!(
            "{} is a Gymnasium environment, which sdkre does not draw: render it with the \
             environment's own `render_mode`",
            policy.task
        )));
    }
    let mut task = def.make(1, 1).map_err(TrainError::from)?;
    let spec = task.spec().clone();
    policy.fits(&spec)?;
    let every = if opts.every > 0 {
        opts.every
    } else {
        ((1.0 / (25.0 * spec.control_dt)).round() as usize).max(1)
    };
    let delay_cs = ((spec.control_dt * every as f32 * 100.0).round() as u16).max(2);
    let (w, h) = (usize::from(opts.width), usize::from(opts.height));

    task.reset(opts.seed);
    let first = task.scene(0);
    let radius = first
        .meshes
        .iter()
        .flat_map(|m| &m.vertices)
        .map(|v| {
            let d = [
                v[0] - first.focus[0],
                v[1] - first.focus[1],
                v[2] - first.focus[2],
            ];
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
        })
        .fold(0.0f32, f32::max);
    let distance = Camera::distance_for(radius);
    let cell = cell_for(radius);
    let height_of_view = first.focus[2];

    let mut bytes = Vec::new();
    let palette = raster::palette();
    let mut enc = gif::Encoder::new(&mut bytes, opts.width, opts.height, &palette)
        .map_err(|e| RenderError::Io(e.to_string()))?;
    enc.set_repeat(gif::Repeat::Infinite)
        .map_err(|e| RenderError::Io(e.to_string()))?;
    let mut draw = |scene: &sdkre_tasks::Scene| -> Result<(), RenderError> {
        let target = if scene.follow {
            [scene.focus[0], scene.focus[1], height_of_view]
        } else {
            first.focus
        };
        let cam = Camera::looking_at(target, distance, h);
        let mut f = Frame::new(w, h);
        f.draw(scene, &cam, target, cell);
        let mut frame = gif::Frame::from_indexed_pixels(opts.width, opts.height, f.pixels, None);
        frame.delay = delay_cs;
        enc.write_frame(&frame)
            .map_err(|e| RenderError::Io(e.to_string()))
    };
    draw(&first)?;
    let (mut frames, mut steps, mut ended) = (1, 0, "frames");
    let (mut scratch, mut cache, mut sr) = (
        Vec::new(),
        crate::trainer::Caches::default(),
        StepResult::default(),
    );
    while frames < opts.max_frames {
        let actions = policy.act_mean(task.observations(), 1, &mut scratch, &mut cache);
        task.step(&actions, &mut sr).map_err(TrainError::from)?;
        steps += 1;
        // After the last step of an episode the env has been reset: that frame is not drawn.
        match sr.dones[0] {
            Done::Terminated => {
                ended = "terminated";
                break;
            }
            Done::Truncated => {
                ended = "truncated";
                break;
            }
            Done::No => {}
        }
        if steps % every == 0 {
            draw(&task.scene(0))?;
            frames += 1;
        }
    }
    enc.into_inner()
        .map_err(|e| RenderError::Io(e.to_string()))?;
    crate::util::atomic::write(out, &bytes)
        .map_err(|e| RenderError::Io(format!("{}: {e}", out.display())))?;
    Ok(GifReport {
        frames,
        every,
        delay_cs,
        steps,
        ended: ended.into(),
        bytes: bytes.len() as u64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// Frames of a GIF: (width, height, delay, palette indices).
    fn decode(path: &Path) -> Vec<(u16, u16, u16, Vec<u8>)> {
        let mut opts = gif::DecodeOptions::new();
        opts.set_color_output(gif::ColorOutput::Indexed);
        let mut d = opts.read_info(std::fs::File::open(path).unwrap()).unwrap();
        let mut out = Vec::new();
        while let Some(f) = d.read_next_frame().unwrap() {
            out.push((f.width, f.height, f.delay, f.buffer.to_vec()));
        }
        out
    }

    #[test]
    fn a_robot_is_followed_over_a_checkered_floor() {
        let cfg = crate::trainer::TrainConfig {
            task: "ant".into(),
            ..Default::default()
        };
        let spec = sdkre_tasks::resolve("ant").unwrap().spec;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let policy = Policy::new(&cfg, spec.obs_width(), spec.act_dim, &mut rng);
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("ant.gif");
        let opts = GifOptions {
            width: 48,
            height: 36,
            every: 1,
            max_frames: 3,
            seed: 1,
        };
        let rep = gif(&policy, &out, &opts).unwrap();
        assert_eq!(
            (rep.frames, rep.steps, rep.ended.as_str()),
            (3, 2, "frames")
        );
        let frames = decode(&out);
        assert_eq!(frames.len(), 3);
        let floor = |i: u8| {
            let c = (usize::from(i).max(1) - 1) / raster::LEVELS;
            c == 2 || c == 3
        };
        for (w, h, delay, px) in &frames {
            assert_eq!((*w, *h), (48, 36));
            assert_eq!(*delay, rep.delay_cs);
            assert!(
                px.iter().filter(|&&i| floor(i)).count() > 100,
                "floor drawn"
            );
            let body = px.iter().filter(|&&i| i != 0 && !floor(i)).count();
            assert!(body > 20, "the ant is drawn: {body} pixels");
        }
    }

    #[test]
    fn bad_options_are_refused() {
        let cfg = crate::trainer::TrainConfig::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let policy = Policy::new(&cfg, 4, 1, &mut rng);
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("x.gif");
        let opts = GifOptions {
            max_frames: 0,
            ..Default::default()
        };
        let e = gif(&policy, &out, &opts).unwrap_err();
        assert_eq!(e.category(), "usage");
        assert!(!out.exists());
        let wrong = Policy::new(&cfg, 5, 1, &mut rng);
        let e = gif(&wrong, &out, &GifOptions::default()).unwrap_err();
        assert_eq!(e.category(), "config", "{e}");
    }

    #[test]
    fn floor_squares_grow_with_the_scene() {
        assert_eq!(cell_for(0.3), 0.25);
        assert_eq!(cell_for(0.9), 0.5);
        assert_eq!(cell_for(1.5), 1.0);
        assert_eq!(cell_for(30.0), 2.0);
    }
}
