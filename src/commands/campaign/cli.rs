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
    fn options(&self) -> super::RunOptions {
        super::RunOptions { multiprocess: self.multiprocess, record: self.record, timeout_s: self.timeout_s }
    }
}

/// Runs a campaign subcommand.
pub fn dispatch(cmd: CampaignCmd) -> Result<ExitCode> {
    use super as c;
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
