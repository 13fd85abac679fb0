//! `--render` for `mimic rollout` and `mimic eval`: episodes drawn frame by frame as text.
//!
//! Each frame is a header line and the env's [`Env::render_text`] picture:
//!
//! ```text
//! episode 1 (seed 0) step 0: reset
//! [....................|....................] x=+0.027 θ=-1.5°
//! episode 1 (seed 0) step 1: action 0, reward 1, return 1
//! [....................|....................] x=+0.027 θ=-1.5°
//! ...
//! episode 1 (seed 0): return 500 in 500 steps (truncated)
//! ```
//!
//! one frame for the reset and one per step, then a line with the return. On a terminal each
//! frame clears the screen and redraws (ANSI `ESC[2J ESC[H`), paced at `--fps` frames per second;
//! anywhere else (a pipe, a file, a test) the frames are printed one after another with no delay.
//! Frames go to stdout, or to stderr with `--json` so that stdout stays one JSON object. The
//! rendered episodes are the first `--render-episodes` of the ones run, with the same seeds:
//! rendering does not change any reported number.

use std::fmt::Write as _;
use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

use anyhow::{bail, Result};
use mimic::env::{Action, Env, Step};

/// The `--render` flags.
#[derive(clap::Args, Clone, Debug)]
pub struct RenderArgs {
    /// Draw the first episode frame by frame as text (on stderr with --json).
    #[arg(long)]
    pub render: bool,
    /// With --render: how many episodes to draw (the first N).
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub render_episodes: usize,
    /// With --render on a terminal: frames per second (no delay when not a terminal).
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
}

/// Where frames go.
#[derive(Clone, Copy)]
enum Target {
    Stdout,
    Stderr,
}

/// Draws episodes frame by frame (see the module docs).
pub struct Renderer {
    target: Target,
    /// A terminal: clear and redraw, paced.
    tty: bool,
    frame_time: Duration,
    last_frame: Option<Instant>,
    episodes: usize,
    /// The episode being drawn (0-based), its seed, step and return.
    episode: usize,
    seed: Option<u64>,
    t: usize,
    ret: f64,
    /// Frame text, reused.
    buf: String,
    /// The first write error (a closed pipe), reported by [`Renderer::finish`].
    error: Option<std::io::Error>,
}

impl Renderer {
    /// A renderer for the flags, or `None` without `--render`; `json`: frames go to stderr.
    pub fn new(args: &RenderArgs, json: bool) -> Result<Option<Self>> {
        if !args.render {
            return Ok(None);
        }
        if !(args.fps.is_finite() && args.fps > 0.0) {
            bail!("--fps {} is not a positive number of frames per second", args.fps);
        }
        if args.render_episodes == 0 {
            bail!("--render-episodes 0 draws nothing; give at least 1 (or leave out --render)");
        }
        let target = if json { Target::Stderr } else { Target::Stdout };
        let tty = match target {
            Target::Stdout => std::io::stdout().is_terminal(),
            Target::Stderr => std::io::stderr().is_terminal(),
        };
        Ok(Some(Self {
            target,
            tty,
            frame_time: Duration::from_secs_f64(1.0 / args.fps),
            last_frame: None,
            episodes: args.render_episodes,
            episode: 0,
            seed: None,
            t: 0,
            ret: 0.0,
            buf: String::new(),
            error: None,
        }))
    }

    /// Whether episode `k` (0-based) is drawn.
    pub fn draws(&self, k: usize) -> bool {
        k < self.episodes
    }

    /// Episode `k`, reset with `seed`, begins: its reset frame.
    pub fn reset(&mut self, k: usize, seed: Option<u64>, env: &dyn Env) {
        (self.episode, self.seed, self.t, self.ret) = (k, seed, 0, 0.0);
        self.buf.clear();
        let head = self.head();
        let _ = writeln!(self.buf, "{head} step 0: reset");
        self.frame(env);
    }

    /// One step: `action` was taken and gave `step`.
    pub fn step(&mut self, env: &dyn Env, action: &Action, step: &Step) {
        self.t += 1;
        self.ret += step.reward;
        self.buf.clear();
        let head = self.head();
        let _ = write!(self.buf, "{head} step {}: action ", self.t);
        match action {
            Action::Discrete(a) => {
                let _ = write!(self.buf, "{a}");
            }
            Action::Continuous(v) => {
                let parts: Vec<String> = v.iter().map(|x| format!("{x:.3}")).collect();
                let _ = write!(self.buf, "[{}]", parts.join(", "));
            }
        }
        let _ = writeln!(self.buf, ", reward {}, return {}", step.reward, self.ret);
        self.frame(env);
    }

    /// [`Renderer::reset`] for `None`, [`Renderer::step`] for a step: the shape of
    /// `mimic::eval::rollout_episode_observed`'s observer.
    pub fn observe(&mut self, k: usize, seed: Option<u64>, env: &dyn Env, step: Option<(&Action, &Step)>) {
        match step {
            None => self.reset(k, seed, env),
            Some((a, s)) => self.step(env, a, s),
        }
    }

    /// The episode ended after `length` steps with return `ret` (`how`: terminated, truncated or
    /// capped).
    pub fn end(&mut self, ret: f64, length: usize, how: &str) {
        let head = self.head();
        let line = format!("{head}: return {ret} in {length} steps ({how})\n");
        self.write(&line);
        // On a terminal, hold the last frame a moment before the next episode's reset clears it.
        if self.tty && self.draws(self.episode + 1) {
            std::thread::sleep(self.frame_time.max(Duration::from_millis(500)));
        }
    }

    /// Report a write error (e.g. a closed pipe), if any.
    pub fn finish(self) -> Result<()> {
        match self.error {
            Some(e) => Err(anyhow::anyhow!("cannot write the rendered frames: {e}")),
            None => Ok(()),
        }
    }

    fn head(&self) -> String {
        match self.seed {
            Some(s) => format!("episode {} (seed {s})", self.episode + 1),
            None => format!("episode {}", self.episode + 1),
        }
    }

    /// The header in `buf` and the env's picture, as one frame.
    fn frame(&mut self, env: &dyn Env) {
        let picture = env.render_text();
        self.buf.push_str(if picture.is_empty() { "(this env draws no picture)" } else { &picture });
        if !self.buf.ends_with('\n') {
            self.buf.push('\n');
        }
        if self.tty {
            // Pace at --fps, then clear the screen and draw from the top-left corner.
            if let Some(last) = self.last_frame {
                if let Some(wait) = self.frame_time.checked_sub(last.elapsed()) {
                    std::thread::sleep(wait);
                }
            }
            self.last_frame = Some(Instant::now());
            self.buf.insert_str(0, "\x1b[2J\x1b[H");
        }
        let frame = std::mem::take(&mut self.buf);
        self.write(&frame);
        self.buf = frame;
    }

    fn write(&mut self, text: &str) {
        if self.error.is_some() {
            return;
        }
        let r = match self.target {
            Target::Stdout => {
                let mut out = std::io::stdout().lock();
                out.write_all(text.as_bytes()).and_then(|_| out.flush())
            }
            Target::Stderr => std::io::stderr().lock().write_all(text.as_bytes()),
        };
        if let Err(e) = r {
            self.error = Some(e);
        }
    }
}
