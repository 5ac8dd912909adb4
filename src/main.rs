//! `quadbench`: the testbench's one command line.

//!
//! Each command is its own module under `commands/`; this file is the command line and the
//! dispatch. The support modules (`host`, `progress`, `ring`, `sched`) serve several commands.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use orchestrator::scenario;

mod commands;
mod host;
mod progress;
mod ring;
mod sched;

#[derive(Parser)]
#[command(
    name = "quadbench",
    version,
    about = "Deterministic multi-process testbench for quadrotor flight controllers"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Cmd>,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a scenario (a built-in name or a TOML file); default: the paper's headline case.
    Run {
        /// Built-in scenario name or path to a scenario file.
        scenario: Option<String>,
        /// Output folder (default: recordings/<scenario>-<UTC time>/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a scenario value with a dotted key, e.g. `--set duration_s=600`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Run plant, estimator and controller in this process (the reference loop).
        #[arg(long)]
        inprocess: bool,
        /// Print each component's pid and command line.
        #[arg(short, long)]
        verbose: bool,
        /// Write no MCAP and no .rrd (summary.json only).
        #[arg(long)]
        no_record: bool,
        /// Pace the clock to the wall clock (HIL mode); the factor scales it (1 = real time, 2 = twice as fast).
        #[arg(long, value_name = "FACTOR", num_args = 0..=1, default_missing_value = "1.0")]
        realtime: Option<f64>,
        /// How processes wait: block, spin, hybrid or hybrid:<µs> (overrides run.wait).
        #[arg(long)]
        wait: Option<String>,
        /// Run every process under SCHED_FIFO at this priority (needs root or CAP_SYS_NICE).
        #[arg(long, value_name = "PRIORITY", num_args = 0..=1, default_missing_value = "10")]
        sched_fifo: Option<i32>,
    },
    /// Rebuild the Rerun .rrd of a run from its MCAP alone.
    ExportRrd {
        /// The MCAP trace.
        mcap: PathBuf,
        /// Where to write the .rrd (default: next to the MCAP, same name).
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// Print a trace's metadata and the same metrics as summary.json, recomputed from the MCAP.
    Inspect {
        /// The MCAP trace.
        mcap: PathBuf,
    },
    /// Measure throughput side by side (in-process vs testbench, recording on vs off).
    Bench {
        /// Scenario to run.
        #[arg(long, default_value = scenario::DEFAULT_SCENARIO)]
        scenario: String,
        /// Ticks per measured run.
        #[arg(long, default_value_t = 40_000)]
        ticks: u64,
        /// Runs per configuration (the best is reported).
        #[arg(long, default_value_t = 3)]
        repeat: u32,
    },
    /// One member of the bare iceoryx2 ring that `bench` measures against (internal).
    #[command(hide = true)]
    RingMember {
        #[arg(long)]
        prefix: String,
        #[arg(long)]
        index: usize,
        #[arg(long)]
        members: usize,
        #[arg(long)]
        cycles: u64,
        #[arg(long)]
        wait: String,
    },
    /// List the built-in scenarios.
    Scenarios,
    /// Print every wire sample's layout (type name, size, each field's offset and type) as JSON.
    Layouts,
    /// Validate a scenario file (or built-in name) without running it.
    Check {
        /// Path to a scenario file, or a built-in name.
        file: String,
        /// Overrides to validate along.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
    },
    /// Run scenarios in-process and print their metrics as a Markdown table.
    Compare {
        /// Scenarios (default: the paper's three cases).
        scenarios: Vec<String>,
    },
    /// Fly a scenario in-process under one fault at a time and print the table (Markdown).
    Sweep {
        /// The scenario (default: the paper's headline case).
        #[arg(default_value = scenario::DEFAULT_SCENARIO)]
        scenario: String,
        /// Overrides (`--set duration_s=25`).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
    },
    /// Campaigns: Monte Carlo and grid studies, on this machine, on Slurm or on Kubernetes.
    #[command(subcommand)]
    Campaign(CampaignCmd),
    /// Run one built-in component (started by `quadbench run`; see README for the contract).
    Component {
        /// `plant`, `estimator` or `controller`.
        role: String,
        /// Estimator only: override the scenario's differentiator (`smf` or `levant`).
        #[arg(long)]
        differentiator: Option<String>,
        /// Estimator only, with `--differentiator levant`: the Lipschitz bound L.
        #[arg(long)]
        lipschitz: Option<f64>,
    },
}

#[derive(Subcommand)]
enum CampaignCmd {
    /// Print the run list (index and values); with --out, write it and the campaign there too.
    Plan {
        /// A campaign file, or a built-in name (`paper-robustness`).
        file: String,
        /// Also write DIR/plan.tsv and DIR/campaign.json.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Fly this process's share: --index, --shard K/N, or the Slurm/Kubernetes task index.
    Run {
        /// The campaign file or built-in name.
        file: String,
        /// The campaign folder (results go to DIR/runs/<index>/summary.json).
        #[arg(long)]
        out: PathBuf,
        /// One run.
        #[arg(long, conflicts_with = "shard")]
        index: Option<u64>,
        /// Every N-th run from K: `--shard K/N`.
        #[arg(long)]
        shard: Option<String>,
        #[command(flatten)]
        opts: CampaignRunArgs,
    },
    /// Every run on this machine with N workers.
    Local {
        /// The campaign file or built-in name.
        file: String,
        /// The campaign folder.
        #[arg(long)]
        out: PathBuf,
        /// Workers (default: the number of cores).
        #[arg(short = 'j', long)]
        jobs: Option<usize>,
        #[command(flatten)]
        opts: CampaignRunArgs,
    },
    /// Write (and with --submit, submit) a Slurm job array that flies the campaign.
    Slurm {
        /// The campaign file or built-in name.
        file: String,
        /// The campaign folder (on a file system every node sees).
        #[arg(long)]
        out: PathBuf,
        /// Array tasks running at once (`--array=0-(N-1)%P`).
        #[arg(long)]
        parallel: Option<u64>,
        /// At most this many array tasks (Slurm's MaxArraySize); more runs are sharded over them.
        #[arg(long, default_value_t = commands::campaign::DEFAULT_MAX_TASKS)]
        max_tasks: u64,
        /// Submit it with sbatch.
        #[arg(long)]
        submit: bool,
        /// With --submit: wait until every task has ended (sbatch --wait).
        #[arg(long, requires = "submit")]
        wait: bool,
        /// More #SBATCH options, e.g. `--sbatch-arg=--partition=long` (repeatable).
        #[arg(long = "sbatch-arg", value_name = "OPTION", allow_hyphen_values = true)]
        sbatch_args: Vec<String>,
        /// Fly each run multi-process.
        #[arg(long)]
        multiprocess: bool,
    },
    /// Write a Kubernetes indexed Job manifest that flies the campaign.
    K8s {
        /// The campaign file or built-in name.
        file: String,
        /// The campaign folder, as mounted in every pod.
        #[arg(long)]
        out: PathBuf,
        /// The container image with `quadbench` on its PATH.
        #[arg(long)]
        image: String,
        /// Pods at once.
        #[arg(long, default_value_t = 8)]
        parallel: u64,
        /// The PersistentVolumeClaim mounted at the campaign folder.
        #[arg(long, default_value = "quadbench-campaign")]
        claim: String,
    },
    /// Gather results.csv and report.md (with pictures) from a campaign folder.
    Collect {
        /// The campaign folder.
        dir: PathBuf,
    },
}

#[derive(clap::Args)]
struct CampaignRunArgs {
    /// Fly each run with every role in its own process (same digest as in-process).
    #[arg(long)]
    multiprocess: bool,
    /// Write each run's MCAP and .rrd into its folder.
    #[arg(long)]
    record: bool,
    /// Give up on a run after this many seconds of wall time (recorded as `timeout`).
    #[arg(long)]
    timeout_s: Option<f64>,
}

impl CampaignRunArgs {
    fn options(&self) -> commands::campaign::RunOptions {
        commands::campaign::RunOptions {
            multiprocess: self.multiprocess,
            record: self.record,
            timeout_s: self.timeout_s,
        }
    }
}

fn campaign(cmd: CampaignCmd) -> Result<ExitCode> {
    use commands::campaign as c;
    match cmd {
        CampaignCmd::Plan { file, out } => c::plan(&file, out.as_deref()),
        CampaignCmd::Run { file, out, index, shard, opts } => {
            c::run(&file, &out, index, shard.as_deref(), &opts.options())
        }
        CampaignCmd::Local { file, out, jobs, opts } => {
            let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            c::local(&file, &out, jobs, &opts.options())
        }
        CampaignCmd::Slurm { file, out, parallel, max_tasks, submit, wait, sbatch_args, multiprocess } => {
            let o = c::SlurmOptions { parallel, max_tasks, submit, wait, sbatch_args, multiprocess };
            c::slurm(&file, &out, &o)
        }
        CampaignCmd::K8s { file, out, image, parallel, claim } => c::k8s(&file, &out, &image, parallel, &claim),
        CampaignCmd::Collect { dir } => c::collect(&dir),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn dispatch(cli: Cli) -> Result<ExitCode> {
    let default_run = Cmd::Run {
        scenario: None,
        out: None,
        sets: Vec::new(),
        inprocess: false,
        verbose: false,
        no_record: false,
        realtime: None,
        wait: None,
        sched_fifo: None,
    };
    match cli.command.unwrap_or(default_run) {
        Cmd::Run { scenario, out, sets, inprocess, verbose, no_record, realtime, wait, sched_fifo } => {
            let flags = commands::run::Flags { inprocess, verbose, record: !no_record, realtime, wait, sched_fifo };
            commands::run::run(scenario.as_deref().unwrap_or(scenario::DEFAULT_SCENARIO), out, sets, flags)
        }
        Cmd::ExportRrd { mcap, output } => commands::inspect::export_rrd(&mcap, output),
        Cmd::Inspect { mcap } => commands::inspect::inspect(&mcap),
        Cmd::Bench { scenario, ticks, repeat } => commands::bench::run(&scenario, ticks, repeat),
        Cmd::RingMember { prefix, index, members, cycles, wait } => {
            let wait = lockstep::WaitStrategy::parse(&wait).context("bad --wait")?;
            let rate = ring::member(&prefix, index, members, cycles, wait)?;
            if index == 0 {
                println!("cycles_per_s {rate}");
            }
            Ok(ExitCode::SUCCESS)
        }
        Cmd::Layouts => commands::info::layouts(),
        Cmd::Scenarios => commands::info::scenarios(),
        Cmd::Check { file, sets } => commands::info::check(&file, &sets),
        Cmd::Compare { scenarios } => commands::study::compare(&scenarios),
        Cmd::Sweep { scenario, sets } => commands::study::sweep(&scenario, &sets),
        Cmd::Campaign(cmd) => campaign(cmd),
        Cmd::Component { role, differentiator, lipschitz } => {
            commands::component::serve(&role, differentiator.as_deref(), lipschitz)
        }
    }
}
