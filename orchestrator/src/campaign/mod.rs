//! Campaigns: Monte Carlo and grid studies over any scenario field.
//!
//! A campaign file names a base scenario, a seed, a number of runs (or a full grid) and any
//! number of `[[vary]]` entries, each over any `--set` key. Run `i`'s resolved scenario is a pure
//! function of (campaign file, `i`): its `--set` values are drawn from counter-based streams
//! of the campaign seed ([`crate::random`]), so the same index gives the same scenario, and so
//! the same trace digest, on any machine and in any order. [`Campaign::run`] gives them;
//! [`Campaign::scenario`] resolves them exactly as `quadbench run <scenario> --set …` would, which
//! is the command that reproduces a run.
//!
//! [`fly`] flies the runs here (one index, a shard, a pool of workers) through the run API;
//! Slurm array tasks and Kubernetes indexed jobs call it on their own index. [`store`] is the
//! folder layout they all share, with atomic writes, so that a killed worker never leaves a
//! half-written result.

mod file;
pub mod fly;
pub mod jobs;
pub mod store;

use crate::random::Stream;
use crate::scenario::{self, Loaded, ScenarioError};

pub use file::{BUILTIN, builtin_names};

/// How a varied value is drawn for each run.
#[derive(Clone, Debug, PartialEq)]
pub enum Draw {
    /// One of these (a grid axis, or a uniform choice in a Monte Carlo campaign).
    Values(Vec<toml::Value>),
    /// Uniform on `[lo, hi]`.
    Uniform {
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// `exp` of a uniform on `[ln lo, ln hi]`.
    LogUniform {
        /// Lower bound (> 0).
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// Normal, truncated to `[lo, hi]` (redrawn until inside).
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation (> 0).
        std: f64,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// A fresh seed per run (an integer in `0..2³¹`).
    Seeds,
    /// One of the campaign's `[[case]]` entries: several `--set`s under one label (a grid
    /// axis, the slowest, or a uniform choice in a Monte Carlo campaign).
    Cases(Vec<Case>),
}

/// A `[[case]]`: what one row of a study changes, under a label.
#[derive(Clone, Debug, PartialEq)]
pub struct Case {
    /// The family it belongs to (`delay`, `drop`, ...), if the file gives one.
    pub group: String,
    /// Its label, unique in the campaign (the value of the `case` column).
    pub label: String,
    /// The `--set`s it applies, after every varied value (so that what it sets wins).
    pub sets: Vec<String>,
    /// The grid axes it pins: `(index into the campaign's vary, value)`. Grid points where
    /// such an axis has another value are left out of the campaign.
    pub pins: Vec<(usize, toml::Value)>,
}

/// One `[[vary]]` entry.
#[derive(Clone, Debug, PartialEq)]
pub struct Vary {
    /// The key as written (`plant.mass_kg`, `initial.pos_world_m[0]`).
    pub key: String,
    /// The scenario key that is set (the key without an element index).
    pub set_key: String,
    /// The element of an array the key names, if it names one.
    pub element: Option<usize>,
    /// How the value is drawn.
    pub draw: Draw,
    /// The drawn number multiplies the base scenario's value (every element of an array).
    pub relative: bool,
    /// The base scenario's value at `set_key`.
    base: toml::Value,
    /// Which counter-based stream its draws come from.
    stream: u64,
}

/// How many runs, and how indices map to values.
#[derive(Clone, Debug, PartialEq)]
pub enum Mode {
    /// `runs` independent draws.
    MonteCarlo {
        /// How many.
        runs: u64,
    },
    /// Every combination of the `values` entries (the first varies slowest), `repeat` times each.
    Grid {
        /// Runs per grid point (with fresh draws for the other entries).
        repeat: u64,
    },
}

/// A loaded, checked campaign.
#[derive(Clone, Debug)]
pub struct Campaign {
    /// Its name.
    pub name: String,
    /// What it studies.
    pub description: String,
    /// `builtin:<name>` or the file path.
    pub origin: String,
    /// The campaign file's text.
    pub source: String,
    /// The base scenario as `quadbench run` takes it: a built-in name, or an absolute path.
    pub scenario_ref: String,
    /// The base scenario, with the fixed `sets` applied.
    pub base: Loaded,
    /// Whether the base is a fleet (`base` is then its first vehicle's scenario, which the varied
    /// keys are checked against; each run flies the whole fleet with its sets on every vehicle).
    pub fleet: bool,
    /// Seed of every draw.
    pub seed: u64,
    /// Runs or grid.
    pub mode: Mode,
    /// Overrides every run gets.
    pub sets: Vec<String>,
    /// The varied keys: the `[[case]]` axis first (key `case`), if there is one, then the
    /// `[[vary]]` entries in file order.
    pub vary: Vec<Vary>,
    /// A grid whose cases pin some axes: the grid points kept, in order (`None`: all of them).
    pub points: Option<Vec<u64>>,
    /// What the campaign was rebased on (`--scenario`, `--set`): part of what it is.
    pub rebase: Rebase,
}

/// A campaign flown on another base scenario, or with more fixed `--set`s, than its file
/// says (`quadbench sweep my.toml`, `campaign local fault-sweep --scenario my.toml`).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Rebase {
    /// The base scenario instead of the file's (a built-in name or a path).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenario: Option<String>,
    /// More fixed `--set`s, after the file's.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sets: Vec<String>,
}

impl Rebase {
    /// Whether it changes nothing.
    pub fn is_empty(&self) -> bool {
        self.scenario.is_none() && self.sets.is_empty()
    }

    /// As command-line arguments (`--scenario S --set K=V …`).
    pub fn args(&self) -> Vec<String> {
        let mut out = Vec::new();
        if let Some(s) = &self.scenario {
            out.extend(["--scenario".to_string(), s.clone()]);
        }
        for set in &self.sets {
            out.extend(["--set".to_string(), set.clone()]);
        }
        out
    }
}

/// One run of a campaign: its index and its `--set` values.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSpec {
    /// The index, `0..len`.
    pub index: u64,
    /// Per `[[vary]]` entry: its key as written and the value it gets (TOML).
    pub values: Vec<(String, String)>,
    /// Every `--set` of the run: the campaign's fixed ones, then the varied ones.
    pub sets: Vec<String>,
}

/// Where each entry's draws come from: one stream per entry, so adding an entry does not
/// change the others' values.
const STREAM_BASE: u64 = 0x4341_4d50_0000_0000;
/// The stream of the `[[case]]` axis (a Monte Carlo campaign's choice of case).
const STREAM_CASES: u64 = 0x4341_5345_0000_0000;
/// A grid whose cases pin axes is enumerated when loaded: at most this many raw points.
const MAX_PINNED_GRID: u64 = 10_000_000;
/// Largest per-run seed (TOML integers are signed; small ones read well).
const MAX_SEED: u64 = (1 << 31) - 1;
/// A truncated normal redraws at most this often, then takes the nearest bound.
const NORMAL_TRIES: u64 = 64;

impl Campaign {
    /// How many runs it has.
    pub fn len(&self) -> u64 {
        match self.mode {
            Mode::MonteCarlo { runs } => runs,
            Mode::Grid { repeat } => {
                self.points.as_ref().map_or_else(|| self.grid_points(), |p| p.len() as u64) * repeat
            }
        }
    }

    /// Whether it has no runs (never, once loaded).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The sizes of the grid axes (`values` and `[[case]]`), in `vary` order, with their index.
    fn axes(&self) -> Vec<(usize, u64)> {
        self.vary.iter().enumerate().filter_map(|(i, v)| v.draw.choices().map(|n| (i, n))).collect()
    }

    fn grid_points(&self) -> u64 {
        self.axes().iter().map(|(_, n)| n).product()
    }

    /// Grid point `point`'s choice on each axis (mixed radix, the first axis slowest), by
    /// index into `vary`.
    fn decode(&self, point: u64) -> Vec<(usize, u64)> {
        let axes = self.axes();
        let mut rest = point;
        let mut picks = Vec::with_capacity(axes.len());
        for (k, (i, _)) in axes.iter().enumerate() {
            let below: u64 = axes[k + 1..].iter().map(|(_, n)| n).product::<u64>().max(1);
            picks.push((*i, rest / below));
            rest %= below;
        }
        picks
    }

    /// Whether a grid point's case agrees with every axis it pins.
    fn consistent(&self, picks: &[(usize, u64)]) -> bool {
        let pick = |axis: usize| picks.iter().find(|(i, _)| *i == axis).map(|(_, p)| *p as usize);
        picks.iter().all(|(i, p)| {
            match &self.vary[*i].draw {
            Draw::Cases(cases) => cases[*p as usize].pins.iter().all(|(axis, value)| {
                matches!((&self.vary[*axis].draw, pick(*axis)), (Draw::Values(x), Some(k)) if &x[k] == value)
            }),
            _ => true,
        }
        })
    }

    /// The kept grid points, when some case pins an axis (see [`Campaign::points`]).
    fn pinned_points(&self) -> Result<Option<Vec<u64>>, String> {
        let pinned =
            self.vary.iter().any(|v| matches!(&v.draw, Draw::Cases(c) if c.iter().any(|c| !c.pins.is_empty())));
        if !pinned || !matches!(self.mode, Mode::Grid { .. }) {
            return Ok(None);
        }
        let raw = self.grid_points();
        if raw > MAX_PINNED_GRID {
            return Err(format!("a grid of {raw} points whose cases pin axes is more than {MAX_PINNED_GRID}"));
        }
        Ok(Some((0..raw).filter(|p| self.consistent(&self.decode(*p))).collect()))
    }

    /// Run `index`'s values (`index < len`).
    pub fn run(&self, index: u64) -> RunSpec {
        let picks = match self.mode {
            Mode::Grid { repeat } => {
                let point = index / repeat.max(1);
                let raw = self.points.as_ref().map_or(point, |p| p.get(point as usize).copied().unwrap_or(0));
                self.decode(raw)
            }
            Mode::MonteCarlo { .. } => Vec::new(),
        };
        let mut values = Vec::with_capacity(self.vary.len());
        let mut case_sets = Vec::new();
        let mut pinned: Vec<(usize, toml::Value)> = Vec::new();
        for (e, v) in self.vary.iter().enumerate() {
            let stream = Stream::new(self.seed, v.stream);
            let choose = |n: usize| match picks.iter().find(|(i, _)| *i == e) {
                Some((_, p)) => *p as usize,
                None => stream.below_or_equal(index, 0, n as u64 - 1) as usize,
            };
            let drawn = match &v.draw {
                Draw::Values(x) => Drawn::Value(x[choose(x.len())].clone()),
                Draw::Cases(cases) => {
                    let case = &cases[choose(cases.len())];
                    case_sets.extend(case.sets.iter().cloned());
                    pinned.extend(case.pins.iter().cloned());
                    values.push((v.key.clone(), case.label.clone()));
                    continue;
                }
                Draw::Uniform { lo, hi } => Drawn::Number(lo + stream.uniform(index, 0) * (hi - lo)),
                Draw::LogUniform { lo, hi } => {
                    Drawn::Number((lo.ln() + stream.uniform(index, 0) * (hi.ln() - lo.ln())).exp())
                }
                Draw::Normal { mean, std, lo, hi } => {
                    let inside = (0..NORMAL_TRIES)
                        .map(|lane| mean + std * stream.normal(index, lane))
                        .find(|x| (*lo..=*hi).contains(x));
                    Drawn::Number(inside.unwrap_or_else(|| mean.clamp(*lo, *hi)))
                }
                Draw::Seeds => Drawn::Value(toml::Value::Integer(stream.below_or_equal(index, 0, MAX_SEED) as i64)),
            };
            values.push((v.key.clone(), v.value_of(drawn).to_string()));
        }
        // What a case pins is what the run gets (a Monte Carlo draw of the axis is overridden).
        for (axis, value) in pinned {
            values[axis].1 = value.to_string();
        }
        let mut sets = self.sets.clone();
        for (v, (_, value)) in self.vary.iter().zip(&values) {
            if !matches!(v.draw, Draw::Cases(_)) {
                sets.push(format!("{}={value}", v.set_key));
            }
        }
        sets.extend(case_sets);
        RunSpec { index, values, sets }
    }

    /// Run `index`'s scenario, resolved as `quadbench run` resolves it from
    /// [`Campaign::command`]'s arguments.
    pub fn scenario(&self, index: u64) -> Result<Loaded, ScenarioError> {
        scenario::load(&self.scenario_ref, &self.run(index).sets)
    }

    /// The case of run `index`, if the campaign has cases.
    pub fn case(&self, index: u64) -> Option<&Case> {
        let spec = self.run(index);
        self.vary.iter().zip(&spec.values).find_map(|(v, (_, label))| match &v.draw {
            Draw::Cases(cases) => cases.iter().find(|c| &c.label == label),
            _ => None,
        })
    }

    /// How scheduled tasks name the campaign (unquoted): the built-in name or the file's
    /// absolute path, then the rebase arguments.
    pub fn file_args(&self) -> Vec<String> {
        let file = match self.origin.strip_prefix("builtin:") {
            Some(name) => name.to_string(),
            None => {
                std::fs::canonicalize(&self.origin).map_or_else(|_| self.origin.clone(), |p| p.display().to_string())
            }
        };
        let mut args = vec![file];
        args.extend(self.rebase.args());
        args
    }

    /// The command line that flies run `index` on its own (same digest), shell-quoted.
    pub fn command(&self, index: u64) -> String {
        let mut cmd = format!("quadbench run {} --inprocess", shell_quote(&self.scenario_ref));
        for set in self.run(index).sets {
            cmd.push_str(" --set ");
            cmd.push_str(&shell_quote(&set));
        }
        cmd
    }
}

/// A drawn number, or a value taken as it is.
enum Drawn {
    Number(f64),
    Value(toml::Value),
}

impl Draw {
    /// How many values a grid axis has (`None`: not a grid axis).
    fn choices(&self) -> Option<u64> {
        match self {
            Draw::Values(x) => Some(x.len() as u64),
            Draw::Cases(c) => Some(c.len() as u64),
            _ => None,
        }
    }
}

impl Vary {
    /// The key as a number axis: an array set whole is drawn by its first element.
    pub fn axis(&self) -> String {
        match (&self.base, self.element) {
            (toml::Value::Array(_), None) => format!("{}[0]", self.key),
            _ => self.key.clone(),
        }
    }

    /// The TOML value the run sets `set_key` to.
    fn value_of(&self, drawn: Drawn) -> toml::Value {
        let scale = |base: &toml::Value, x: f64| match base.as_float().or_else(|| base.as_integer().map(|i| i as f64)) {
            Some(b) if self.relative => toml::Value::Float(b * x),
            _ => toml::Value::Float(x),
        };
        let whole = |base: &toml::Value, d: &Drawn| match d {
            Drawn::Value(v) => v.clone(),
            Drawn::Number(x) => match base {
                toml::Value::Array(items) if self.relative => {
                    toml::Value::Array(items.iter().map(|b| scale(b, *x)).collect())
                }
                _ => scale(base, *x),
            },
        };
        match (self.element, &self.base) {
            (Some(i), toml::Value::Array(items)) => {
                let mut items = items.clone();
                if let Some(slot) = items.get_mut(i) {
                    *slot = whole(slot, &drawn);
                }
                toml::Value::Array(items)
            }
            _ => whole(&self.base, &drawn),
        }
    }
}

/// `s` as one shell word.
pub fn shell_quote(s: &str) -> String {
    if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "-_./:=+,@".contains(c)) {
        s.to_string()
    } else if s.contains('\'') && !s.chars().any(|c| "\"$`\\!".contains(c)) {
        // Inside double quotes only `"`, `$`, `` ` ``, `\` and `!` are special: TOML's literal
        // strings ('text') then read as they are written.
        format!("\"{s}\"")
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// Loads a built-in campaign by name, or a campaign file by path, and checks it: every key,
/// bound and value, against the base scenario, before anything runs.
pub fn load(name_or_path: &str) -> Result<Campaign, ScenarioError> {
    file::load(name_or_path, &Rebase::default())
}

/// [`load`], on another base scenario or with more fixed `--set`s.
pub fn load_rebased(name_or_path: &str, rebase: &Rebase) -> Result<Campaign, ScenarioError> {
    file::load(name_or_path, rebase)
}

/// Parses and checks campaign TOML; `origin` names it in errors and locates relative paths.
pub fn parse(origin: &str, source: &str) -> Result<Campaign, ScenarioError> {
    file::parse(origin, source, &Rebase::default())
}

/// [`parse`], rebased.
pub fn parse_rebased(origin: &str, source: &str, rebase: &Rebase) -> Result<Campaign, ScenarioError> {
    file::parse(origin, source, rebase)
}

#[cfg(test)]
mod tests;
