//! The `campaign` subcommands' command line.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Subcommand;

/// `quadbench campaign …`.
#[derive(Subcommand)]
pub enum CampaignCmd {
    /// Print the run list (index and values); with --out, write it and the campaign there too.
    Plan {
        /// A campaign file, or a built-in name (`paper-robustness`).
        file: String,
        #[command(flatten)]
        rebase: RebaseArgs,
        /// Also write DIR/plan.tsv and DIR/campaign.json.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Fly this process's share: --index, --shard K/N, or the Slurm/Kubernetes task index.
    Run {
        /// The campaign file or built-in name.
        file: String,
        #[command(flatten)]
        rebase: RebaseArgs,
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
        #[command(flatten)]
        rebase: RebaseArgs,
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
        #[command(flatten)]
        rebase: RebaseArgs,
        /// The campaign folder (on a file system every node sees).
        #[arg(long)]
        out: PathBuf,
        /// Array tasks running at once (`--array=0-(N-1)%P`).
        #[arg(long)]
        parallel: Option<u64>,
        /// At most this many array tasks (Slurm's MaxArraySize); more runs are sharded over them.
        #[arg(long, default_value_t = super::DEFAULT_MAX_TASKS)]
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
        #[command(flatten)]
        rebase: RebaseArgs,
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

/// Flying a campaign on another base scenario, or with more fixed sets.
#[derive(clap::Args)]
pub struct RebaseArgs {
    /// The base scenario instead of the campaign file's (a built-in name or a file).
    #[arg(long)]
    scenario: Option<String>,
    /// More fixed overrides for every run, after the file's (`--set duration_s=25`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    sets: Vec<String>,
}

impl RebaseArgs {
    /// Loads the campaign, rebased.
    fn load(&self, file: &str) -> Result<orchestrator::campaign::Campaign> {
        let rebase = orchestrator::campaign::Rebase { scenario: self.scenario.clone(), sets: self.sets.clone() };
        Ok(orchestrator::campaign::load_rebased(file, &rebase)?)
    }
}

/// How each run is flown.
#[derive(clap::Args)]
pub struct CampaignRunArgs {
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
    fn options(&self) -> orchestrator::campaign::fly::RunOptions {
        orchestrator::campaign::fly::RunOptions {
            multiprocess: self.multiprocess,
            record: self.record,
            timeout_s: self.timeout_s,
            built_from: crate::process::built_from(),
        }
    }
}

/// Runs a campaign subcommand.
pub fn dispatch(cmd: CampaignCmd) -> Result<ExitCode> {
    use super as c;
    match cmd {
        CampaignCmd::Plan { file, rebase, out } => c::plan(&rebase.load(&file)?, out.as_deref()),
        CampaignCmd::Run { file, rebase, out, index, shard, opts } => {
            c::run(&rebase.load(&file)?, &out, index, shard.as_deref(), &opts.options())
        }
        CampaignCmd::Local { file, rebase, out, jobs, opts } => {
            let (code, _) = c::local(&rebase.load(&file)?, &out, c::default_jobs(jobs), &opts.options())?;
            if code == ExitCode::SUCCESS {
                println!("collect with: quadbench campaign collect {}", out.display());
            }
            Ok(code)
        }
        CampaignCmd::Slurm { file, rebase, out, parallel, max_tasks, submit, wait, sbatch_args, multiprocess } => {
            let o = c::SlurmOptions { parallel, max_tasks, submit, wait, sbatch_args, multiprocess };
            c::slurm(&rebase.load(&file)?, &out, &o)
        }
        CampaignCmd::K8s { file, rebase, out, image, parallel, claim } => {
            c::k8s(&rebase.load(&file)?, &out, &image, parallel, &claim)
        }
        CampaignCmd::Collect { dir } => c::collect(&dir),
    }
}
