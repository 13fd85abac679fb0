//! The terminal UI of `--expert human` (feature `tui`): ratatui on crossterm; see the parent
//! module for what it shows and how it paces.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use mimic::algos::dagger::{DaggerTrainer, RoundReport};
use mimic::policy::LearnedPolicy;
use mimic::env::{Action, EnvSpec, Simulator};
use mimic::experts::{Expert, ExpertError};
use mimic::policy::Policy;
use mimic::rng::Rng;
use ratatui::layout::{Constraint, Layout};
use ratatui::text::{Line, Text};
use ratatui::widgets::{Block, Borders, Paragraph, Wrap};
use ratatui::DefaultTerminal;

use super::keys::{show, KeyMap};
use super::{terminal, HumanArgs, Mode, Pace, Session};

/// What the UI shows besides the frame; shared with the command that runs the session.
#[derive(Clone, Debug, Default)]
pub struct Shared {
    /// DAgger round (1-based) and β, when in `mimic dagger`.
    pub round: Option<(usize, f64)>,
    /// Labels before this session (a resumed run's).
    pub labels_before: usize,
    /// Labels of this session.
    pub labels: usize,
    /// Takeovers of this session.
    pub takeovers: usize,
    /// The person pressed q.
    pub quit: bool,
    /// The learner whose proposal is shown (label mode).
    pub learner: Option<LearnedPolicy>,
    /// The episode (1-based) and its step and return.
    pub episode: usize,
    /// Steps of the episode.
    pub step: usize,
    /// Return of the episode so far.
    pub ret: f64,
}

impl Shared {
    /// The counters, without the learner.
    fn clone_counts(&self) -> Shared {
        Shared {
            round: self.round,
            labels_before: self.labels_before,
            labels: self.labels,
            takeovers: self.takeovers,
            quit: self.quit,
            learner: None,
            episode: self.episode,
            step: self.step,
            ret: self.ret,
        }
    }
}

/// A person's answer.
enum Input {
    Act(Action),
    Toggle,
    Advance,
    Quit,
    /// A signal asked the run to stop (SIGINT from outside, SIGTERM, SIGHUP: the terminal closed).
    Interrupted(String),
}

/// How often the key loop looks at the stop request and the terminal's size.
const KEY_POLL: Duration = Duration::from_millis(100);

/// What the terminal's input (stdin, which [`Ui::open`] checked is the terminal) has.
enum TtyInput {
    /// Bytes to read.
    Ready,
    /// Nothing within the wait.
    Quiet,
    /// The terminal hung up (closed), or stdin is no longer readable.
    HungUp,
}

/// Wait up to `wait` for input on stdin with poll(2).
#[cfg(unix)]
fn terminal_input(wait: Duration) -> TtyInput {
    let mut fd = libc::pollfd { fd: 0, events: libc::POLLIN, revents: 0 };
    let ms = wait.as_millis().min(i32::MAX as u128) as i32;
    // SAFETY: one valid pollfd on the stack, count 1; poll(2) writes only its `revents`.
    let n = unsafe { libc::poll(&mut fd, 1, ms) };
    if n < 0 {
        // EINTR (a signal arrived): the caller looks at the stop request next.
        return TtyInput::Quiet;
    }
    if fd.revents & (libc::POLLHUP | libc::POLLERR | libc::POLLNVAL) != 0 {
        TtyInput::HungUp
    } else if fd.revents & libc::POLLIN != 0 {
        TtyInput::Ready
    } else {
        TtyInput::Quiet
    }
}

#[cfg(not(unix))]
fn terminal_input(wait: Duration) -> TtyInput {
    match event::poll(wait) {
        Ok(true) => TtyInput::Ready,
        Ok(false) => TtyInput::Quiet,
        Err(_) => TtyInput::HungUp,
    }
}

/// The terminal UI.
pub struct Ui {
    term: Option<DefaultTerminal>,
    title: String,
    mode: Mode,
    pace: Pace,
    frame_time: Duration,
    keys: KeyMap,
    started: Instant,
    last_step: Option<Instant>,
    /// The last action key pressed (held in fps pacing).
    held: Option<Action>,
    /// Who acts in takeover mode.
    human_control: bool,
    /// A line about the last step.
    message: String,
    /// The shared counters.
    pub shared: Arc<Mutex<Shared>>,
    /// The run's stop request (signals), seen by the key loop within [`KEY_POLL`].
    stop: mimic::experts::Stop,
    /// What to draw again after a resize: the last frame and proposal.
    last_frame: Option<(String, Option<Action>)>,
    /// The terminal's size (columns, rows) at the last draw.
    drawn_size: Option<(u16, u16)>,
}

impl Ui {
    /// Open the full-screen UI (an error if stdin or stdout is not a terminal).
    pub fn open(title: String, spec: &EnvSpec, mode: Mode, args: &HumanArgs) -> Result<Self> {
        let keys = KeyMap::for_env(spec)?;
        let pace = args.pace(spec, mode)?;
        terminal()?;
        let term = ratatui::try_init().context("cannot open the terminal UI")?;
        // Create crossterm's event source now: it installs the SIGWINCH handler that turns a
        // resize into an event, and a resize before it exists is lost (the signal's default
        // action is to ignore it).
        event::poll(Duration::ZERO).context("cannot read the terminal's events")?;
        Ok(Self {
            term: Some(term),
            title,
            mode,
            pace,
            frame_time: Duration::from_secs_f64(1.0 / args.fps),
            keys,
            started: Instant::now(),
            last_step: None,
            held: None,
            human_control: false,
            message: String::new(),
            shared: Arc::new(Mutex::new(Shared::default())),
            stop: mimic::experts::Stop::new(),
            last_frame: None,
            drawn_size: None,
        })
    }

    /// Stop waiting for keys once `stop` is requested (the command's signal handlers).
    pub fn watch(&mut self, stop: &mimic::experts::Stop) {
        self.stop = stop.clone();
    }

    fn shared(&self) -> std::sync::MutexGuard<'_, Shared> {
        self.shared.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The session's record so far.
    pub fn session(&self) -> Session {
        let s = self.shared();
        let secs = self.started.elapsed().as_secs_f64();
        Session {
            mode: format!("{:?}", self.mode).to_lowercase(),
            labels: s.labels,
            seconds: secs,
            labels_per_minute: if secs > 0.0 { s.labels as f64 * 60.0 / secs } else { 0.0 },
            takeovers: s.takeovers,
            quit: s.quit,
        }
    }

    /// Close the UI and give the terminal back.
    pub fn close(&mut self) {
        if self.term.take().is_some() {
            ratatui::restore();
        }
    }

    fn draw(&mut self, frame: &str, proposal: Option<&Action>) -> Result<()> {
        self.last_frame = Some((frame.to_string(), proposal.cloned()));
        self.drawn_size = crossterm::terminal::size().ok();
        let s = self.shared().clone_counts();
        // The return is known where the UI steps the env itself (takeover); an expert sees no
        // rewards.
        let ret = if self.mode == Mode::Takeover { format!("  return {:.2}", s.ret) } else { String::new() };
        let mut status = vec![Line::from(format!(
            "episode {}  step {}{ret}    labels: {} this session, {} in all",
            s.episode,
            s.step,
            s.labels,
            s.labels_before + s.labels
        ))];
        if let Some((round, beta)) = s.round {
            let beta = if self.mode == Mode::Takeover {
                "— (HG-DAgger: the person gates)".to_string()
            } else {
                format!("{beta:.3}")
            };
            status.push(Line::from(format!("round {round}   β = {beta}")));
        }
        if let Some(a) = proposal {
            status.push(Line::from(format!("learner proposes: {}", show(a))));
        }
        if self.mode == Mode::Takeover {
            let who = if self.human_control { "YOU (t hands back)" } else { "the learner (t takes over)" };
            status.push(Line::from(format!("control: {who}   takeovers: {}", s.takeovers)));
        }
        if let Some(a) = &self.held {
            if self.pace == Pace::Fps && (self.mode == Mode::Drive || self.human_control) {
                status.push(Line::from(format!("held action: {}", show(a))));
            }
        }
        if !self.message.is_empty() {
            status.push(Line::from(self.message.clone()));
        }
        let pace = match self.pace {
            Pace::Fps => {
                format!("a step every {:.0} ms, last key held", self.frame_time.as_secs_f64() * 1000.0)
            }
            Pace::Wait => "a step per key".to_string(),
        };
        let mut help = format!("keys: {}", self.keys.help());
        match self.mode {
            Mode::Label => help.push_str("  Enter = agree with the learner"),
            Mode::Takeover => help.push_str("  t = take over / hand back  Enter = let the learner step"),
            Mode::Drive => {}
        }
        help.push_str(&format!("  q = quit and save   ({pace})"));
        let title = format!(" {} · {:?} mode ", self.title, self.mode);
        let frame_text = Text::from(frame.to_string());
        let n_status = status.len() as u16 + 2;
        if let Some(term) = self.term.as_mut() {
            term.draw(|f| {
                let [top, mid, bottom] = Layout::vertical([
                    Constraint::Min(3),
                    Constraint::Length(n_status),
                    Constraint::Length(4),
                ])
                .areas(f.area());
                f.render_widget(
                    Paragraph::new(frame_text).block(Block::default().borders(Borders::ALL).title(title)),
                    top,
                );
                f.render_widget(
                    Paragraph::new(status).block(Block::default().borders(Borders::ALL).title(" status ")),
                    mid,
                );
                f.render_widget(
                    Paragraph::new(help)
                        .wrap(Wrap { trim: true })
                        .block(Block::default().borders(Borders::ALL).title(" keys ")),
                    bottom,
                );
            })?;
        }
        Ok(())
    }

    /// Draw the last frame again (after a resize).
    fn redraw(&mut self) -> Result<()> {
        if let Some((frame, proposal)) = self.last_frame.take() {
            self.draw(&frame, proposal.as_ref())?;
        }
        Ok(())
    }

    /// Read one key (waiting at most `timeout`, forever when `None`), in slices of [`KEY_POLL`]
    /// so that a stop request ends the wait; a resize redraws the last frame.
    fn key(&mut self, timeout: Option<Duration>) -> Result<Option<Input>> {
        let deadline = timeout.map(|t| Instant::now() + t);
        loop {
            if let Some(why) = self.stop.requested() {
                return Ok(Some(Input::Interrupted(why)));
            }
            let wait = match deadline {
                Some(d) => d.saturating_duration_since(Instant::now()),
                None => KEY_POLL,
            };
            // Wait on the terminal ourselves: after a hang-up crossterm's poll spins on the
            // end of input inside one call (it never returns to see the stop request), so it is
            // only asked once the terminal has input, or for events it has already buffered.
            let ready = match terminal_input(wait.min(KEY_POLL)) {
                TtyInput::HungUp => {
                    return Ok(Some(Input::Interrupted("the terminal closed (its input hung up)".into())))
                }
                TtyInput::Ready => true,
                TtyInput::Quiet => false,
            };
            // A size that differs from the last draw's is redrawn even without its Resize event
            // (one that arrived while the UI was drawing, say).
            if self.term.is_some() && crossterm::terminal::size().ok() != self.drawn_size {
                self.redraw()?;
            }
            if !event::poll(Duration::ZERO)? {
                if !ready && deadline.is_some_and(|d| Instant::now() >= d) {
                    return Ok(None);
                }
                continue;
            }
            let ev = event::read()?;
            if let Event::Resize(..) = ev {
                self.redraw()?;
                continue;
            }
            let Event::Key(k) = ev else { continue };
            if k.kind == KeyEventKind::Release {
                continue;
            }
            let input = match k.code {
                KeyCode::Char('q') => Some(Input::Quit),
                KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => Some(Input::Quit),
                KeyCode::Char('t') => Some(Input::Toggle),
                KeyCode::Enter | KeyCode::Char('.') => Some(Input::Advance),
                code => self.keys.action(code).map(Input::Act),
            };
            if input.is_some() {
                return Ok(input);
            }
        }
    }

    fn quit(&mut self) -> ExpertError {
        self.shared().quit = true;
        ExpertError::Stopped { expert: "human".into(), why: "the person quit (q)".into() }
    }

    /// The person's action for the state in `frame` (drive and label modes; takeover under the
    /// person's control), paced.
    fn person_acts(&mut self, frame: &str, proposal: Option<&Action>) -> Result<Action, ExpertError> {
        let ui_err = |e: anyhow::Error| ExpertError::Act { expert: "human".into(), why: format!("{e:#}") };
        loop {
            self.draw(frame, proposal).map_err(ui_err)?;
            let wait_for_key = self.pace == Pace::Wait || self.mode == Mode::Label || self.held.is_none();
            let timeout = if wait_for_key {
                None
            } else {
                let next = self.last_step.map_or(Instant::now(), |t| t + self.frame_time);
                Some(next.saturating_duration_since(Instant::now()))
            };
            match self.key(timeout).map_err(ui_err)? {
                Some(Input::Quit) => return Err(self.quit()),
                Some(Input::Interrupted(why)) => {
                    return Err(ExpertError::Stopped { expert: "human".into(), why })
                }
                Some(Input::Act(a)) => {
                    self.held = Some(a.clone());
                    if wait_for_key {
                        return Ok(self.stepped(a));
                    }
                }
                Some(Input::Advance) if self.mode == Mode::Label => {
                    if let Some(a) = proposal {
                        return Ok(self.stepped(a.clone()));
                    }
                }
                Some(Input::Toggle) if self.mode == Mode::Takeover => {
                    return Err(ExpertError::Stopped { expert: "human".into(), why: "hand back".into() });
                }
                Some(_) => {}
                None => {
                    let a = self.held.clone().expect("a held key");
                    return Ok(self.stepped(a));
                }
            }
        }
    }

    fn stepped(&mut self, a: Action) -> Action {
        self.last_step = Some(Instant::now());
        self.message = format!("last action: {}", show(&a));
        a
    }
}

impl Drop for Ui {
    fn drop(&mut self) {
        self.close();
    }
}

/// The person as an [`Expert`]: `drive` (collect) and `label` (dagger) modes.
pub struct HumanExpert {
    ui: Ui,
}

impl HumanExpert {
    /// The expert, on an open UI.
    pub fn new(ui: Ui) -> Self {
        Self { ui }
    }
    /// The shared counters.
    pub fn shared(&self) -> Arc<Mutex<Shared>> {
        Arc::clone(&self.ui.shared)
    }
    /// The session so far.
    pub fn session(&self) -> Session {
        self.ui.session()
    }
    /// Close the UI.
    pub fn close(&mut self) {
        self.ui.close()
    }
}

impl Expert for HumanExpert {
    fn label(&mut self, sim: &dyn Simulator, obs: &[f32], _rng: &mut Rng) -> Result<Action, ExpertError> {
        let proposal = {
            let mut s = self.ui.shared();
            s.learner.as_mut().map(|p| p.act(obs, &mut mimic::rng::split(0, "human/proposal")))
        };
        let a = self.ui.person_acts(&sim.render_text(), proposal.as_ref())?;
        let mut s = self.ui.shared();
        s.labels += 1;
        s.step += 1;
        Ok(a)
    }
    fn reset(&mut self) {
        // A key held at the end of one episode does not drive the next one's first steps.
        self.ui.held = None;
        let mut s = self.ui.shared();
        s.episode += 1;
        s.step = 0;
        s.ret = 0.0;
    }
    fn name(&self) -> String {
        "human".into()
    }
    fn watch(&mut self, stop: &mimic::experts::Stop) {
        self.ui.watch(stop)
    }
}

/// One HG-DAgger round (takeover mode) with the library's DAgger pieces: the learner drives, the
/// person takes over with `t` and hands back with `t`; only the states under the person's control
/// are labelled ([`DaggerTrainer::record_step`]). `Ok(None)`: the run is finished. A quit is
/// `Err` of [`ExpertError::Stopped`] inside the error, with the round in progress kept.
pub fn takeover_round(
    ui: &mut Ui,
    trainer: &mut DaggerTrainer,
    env: &mut dyn Simulator,
) -> Result<Option<RoundReport>> {
    if trainer.is_finished() {
        return Ok(None);
    }
    let spec = env.spec().clone();
    let dim = spec.observation_space.flat_dim();
    let (mut obs, mut prev) = (vec![0.0f32; dim], vec![0.0f32; dim]);
    let cap = mimic::eval::episode_step_cap(&spec, env.tabular());
    let started = Instant::now();
    let labels_before = ui.shared().labels;
    'round: while !trainer.round_target_met() {
        let seed = trainer.begin_episode()?;
        env.reset(Some(seed), &mut obs)?;
        {
            let mut s = ui.shared();
            s.episode += 1;
            s.step = 0;
            s.ret = 0.0;
        }
        ui.human_control = false;
        ui.held = None;
        let mut t = 0usize;
        loop {
            if trainer.budget_spent() {
                break 'round;
            }
            let proposal = trainer.learner_action(&obs);
            let frame = env.render_text();
            let (a, human) = if ui.human_control {
                match ui.person_acts(&frame, Some(&proposal)) {
                    Ok(a) => (a, true),
                    Err(ExpertError::Stopped { why, .. }) if why == "hand back" => {
                        ui.human_control = false;
                        ui.message = "handed back to the learner".into();
                        continue;
                    }
                    Err(e) => return Err(e.into()),
                }
            } else {
                ui.draw(&frame, Some(&proposal))?;
                let timeout = match ui.pace {
                    Pace::Wait => None,
                    Pace::Fps => {
                        let next = ui.last_step.map_or(Instant::now(), |t| t + ui.frame_time);
                        Some(next.saturating_duration_since(Instant::now()))
                    }
                };
                match ui.key(timeout)? {
                    Some(Input::Quit) => return Err(ui.quit().into()),
                    Some(Input::Interrupted(why)) => {
                        return Err(ExpertError::Stopped { expert: "human".into(), why }.into())
                    }
                    Some(Input::Toggle) => {
                        ui.human_control = true;
                        ui.held = None;
                        ui.shared().takeovers += 1;
                        ui.message = "you have control".into();
                        continue;
                    }
                    Some(Input::Advance) if ui.pace == Pace::Wait => (ui.stepped(proposal), false),
                    None => (ui.stepped(proposal), false),
                    Some(_) => continue,
                }
            };
            prev.copy_from_slice(&obs);
            let step = env.step(&a, &mut obs)?;
            trainer.record_step(human.then_some((&prev[..], &a)), step.reward, human)?;
            {
                let mut s = ui.shared();
                s.step += 1;
                s.ret += step.reward;
                s.labels += human as usize;
            }
            t += 1;
            if step.done() || t >= cap {
                break;
            }
        }
    }
    let labels = ui.shared().labels - labels_before;
    let secs = (labels > 0).then(|| started.elapsed().as_secs_f64() / labels as f64);
    ui.message = "training on the labels…".into();
    let _ = ui.draw("", None);
    Ok(Some(trainer.finish_round(env, secs)?))
}
