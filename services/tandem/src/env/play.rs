//! `tandem env play`: one episode at a time in the terminal.
//!
//! The key map is the web UI's: ← left (0, counter-clockwise), → right (1,
//! clockwise), ↑ front (2, outward), ↓ back (3, inward).

use std::io::{IsTerminal, Write, stdout};
use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::Args;
use crossterm::event::{self, Event as TermEvent, KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
use crossterm::style::{Color, Print, ResetColor, SetForegroundColor};
use crossterm::{cursor, execute, queue, terminal};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tandem_env::{Action, GridConfig, GridWorld, Layout, StepOutcome, plan};

use super::args::{ConfigArg, load_layout};
use super::render::{Ink, draw};

/// Arguments of `tandem env play`.
#[derive(Debug, Args)]
pub struct PlayArgs {
    /// Play this layout; without it layouts are sampled.
    #[arg(long, value_name = "FILE")]
    layout: Option<PathBuf>,
    /// Seed for sampled layouts.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    config: ConfigArg,
}

/// What the player sees besides the grid.
struct Session {
    config: GridConfig,
    fixed: Option<Layout>,
    rng: ChaCha8Rng,
    layout: Layout,
    world: GridWorld,
    optimum: Option<i64>,
    total: i64,
    last: Option<(Action, StepOutcome)>,
}

impl Session {
    fn new(config: GridConfig, fixed: Option<Layout>, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let layout = fixed
            .clone()
            .unwrap_or_else(|| Layout::sample(&config, &mut rng));
        let world = GridWorld::new(config, &layout);
        let mut session = Self {
            config,
            fixed,
            rng,
            layout,
            world,
            optimum: None,
            total: 0,
            last: None,
        };
        session.restart(false);
        session
    }

    fn restart(&mut self, new_layout: bool) {
        if new_layout {
            self.layout = self
                .fixed
                .clone()
                .unwrap_or_else(|| Layout::sample(&self.config, &mut self.rng));
        }
        self.world = GridWorld::new(self.config, &self.layout);
        self.optimum = plan(&self.world).ok().map(|p| p.return_);
        self.total = 0;
        self.last = None;
    }

    fn act(&mut self, action: Action) {
        if let Ok(outcome) = self.world.step(action) {
            self.total += i64::from(outcome.reward);
            self.last = Some((action, outcome));
        }
    }

    fn status_lines(&self) -> Vec<String> {
        let w = &self.world;
        let (s, r) = w.position();
        let mut lines = vec![
            format!(
                "step {}/{}   end effector (sector {s}, ring {r})   payload {}/{}   trees left {}",
                w.steps(),
                self.config.max_steps,
                w.payload(),
                self.config.p_max,
                w.trees_left()
            ),
            match &self.last {
                None => "no step yet".to_owned(),
                Some((a, o)) => format!(
                    "last: {} ({}) -> {}, reward {:+}",
                    a.name(),
                    a.index(),
                    o.event.name(),
                    o.reward
                ),
            },
            format!(
                "return {}   optimal {}",
                self.total,
                self.optimum.map_or("-".to_owned(), |o| o.to_string())
            ),
        ];
        if w.is_done() {
            let verdict = match self.last {
                Some((_, o)) if o.success() => "GOAL: every tree stored",
                Some((_, o)) if o.truncated => "TRUNCATED: out of steps",
                _ => "TRAPPED: every action is blocked",
            };
            lines.push(format!("{verdict}.  r replay  n new layout  q quit"));
        } else {
            lines.push(
                "keys: <- left (0, CCW)  -> right (1, CW)  ^ front (2, out)  v back (3, in)   r restart  n new  q quit"
                    .to_owned(),
            );
        }
        lines.push(
            "legend: S storage  @ end effector  T trees to cut  x trees blocked (head full)  % trees shadowed"
                .to_owned(),
        );
        lines
    }
}

/// Runs the interactive loop until the player quits.
pub fn run(args: &PlayArgs) -> Result<()> {
    if !std::io::stdin().is_terminal() || !stdout().is_terminal() {
        bail!("tandem env play needs an interactive terminal (stdin and stdout are not a TTY)");
    }
    let config = args.config.load()?;
    let fixed = args
        .layout
        .as_ref()
        .map(|p| load_layout(&config, p))
        .transpose()?;
    let mut session = Session::new(config, fixed, args.seed);
    terminal::enable_raw_mode()?;
    execute!(stdout(), terminal::EnterAlternateScreen, cursor::Hide)?;
    let result = event_loop(&mut session);
    // Restore the terminal whatever happened in the loop.
    let _ = execute!(stdout(), cursor::Show, terminal::LeaveAlternateScreen);
    let _ = terminal::disable_raw_mode();
    result
}

fn event_loop(session: &mut Session) -> Result<()> {
    loop {
        render(session)?;
        let TermEvent::Key(KeyEvent {
            code,
            kind,
            modifiers,
            ..
        }) = event::read()?
        else {
            continue;
        };
        if kind == KeyEventKind::Release {
            continue;
        }
        match code {
            KeyCode::Char('q') | KeyCode::Esc => return Ok(()),
            KeyCode::Char('c') if modifiers.contains(KeyModifiers::CONTROL) => return Ok(()),
            KeyCode::Char('r') => session.restart(false),
            KeyCode::Char('n') => session.restart(true),
            KeyCode::Left => session.act(Action::Left),
            KeyCode::Right => session.act(Action::Right),
            KeyCode::Up => session.act(Action::Front),
            KeyCode::Down => session.act(Action::Back),
            _ => {}
        }
    }
}

fn render(session: &Session) -> Result<()> {
    let ring_width = (12.0 / f64::from(session.config.n_r)).clamp(2.0, 4.0);
    let frame = draw(&session.world, ring_width);
    let mut out = stdout().lock();
    queue!(
        out,
        terminal::Clear(terminal::ClearType::All),
        cursor::MoveTo(0, 0)
    )?;
    for (y, row) in frame.iter().enumerate() {
        queue!(out, cursor::MoveTo(0, y as u16))?;
        for &(ch, ink) in row {
            let color = match ink {
                Ink::Plain => Color::DarkGrey,
                Ink::EndEffector => Color::Yellow,
                Ink::Subgoal => Color::Green,
                Ink::Blocked => Color::Red,
                Ink::Storage => Color::Cyan,
            };
            queue!(out, SetForegroundColor(color), Print(ch))?;
        }
    }
    queue!(out, ResetColor)?;
    for (i, line) in session.status_lines().iter().enumerate() {
        queue!(
            out,
            cursor::MoveTo(0, (frame.len() + 1 + i) as u16),
            Print(line)
        )?;
    }
    out.flush()?;
    Ok(())
}
