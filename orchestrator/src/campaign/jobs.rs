//! A campaign handed to a cluster's own scheduler: a Slurm job array (`sbatch --array`) or a
//! Kubernetes indexed Job, written as text. Each task runs `quadbench campaign run` on its index
//! (or its shard, when there are more runs than the array may have tasks); the folder is the same
//! as a local campaign's, so `campaign collect` does not care who ran what.

use std::path::Path;

use super::{Campaign, shell_quote};

/// Slurm's default `MaxArraySize` is 1001: at most 1000 tasks per array by default.
pub const DEFAULT_MAX_TASKS: u64 = 1000;

/// What `campaign slurm` was asked for.
#[derive(Clone, Debug)]
pub struct SlurmOptions {
    /// Tasks running at once (`%P` of `--array`).
    pub parallel: Option<u64>,
    /// At most this many array tasks; with fewer tasks than runs each task flies a shard.
    pub max_tasks: u64,
    /// Submit it (`sbatch`), else only write the script.
    pub submit: bool,
    /// With `submit`: wait until every task has ended (`sbatch --wait`).
    pub wait: bool,
    /// More `#SBATCH` options, each as `--opt=value`.
    pub sbatch_args: Vec<String>,
    /// Fly each run multi-process.
    pub multiprocess: bool,
}

/// The Slurm job array that flies `c` into `out` (absolute) with the testbench `exe`, and how
/// many array tasks it has; `logs` is where each task's output goes.
pub fn slurm_script(c: &Campaign, out: &Path, logs: &Path, exe: &Path, o: &SlurmOptions) -> (String, u64) {
    let n = c.len();
    let tasks = n.min(o.max_tasks.max(1));
    let throttle = o.parallel.map(|p| format!("%{p}")).unwrap_or_default();
    let mut script = format!(
        "#!/bin/bash\n\
         # The campaign `{name}` ({n} runs) as a Slurm job array, written by `quadbench campaign slurm`.\n\
         # Each task flies its run{s} into {out}; resubmitting skips the runs already done.\n\
         #SBATCH --job-name=qb-{name}\n\
         #SBATCH --array=0-{last}{throttle}\n\
         #SBATCH --output={logs}/%A_%a.out\n\
         #SBATCH --cpus-per-task={cpus}\n",
        name = c.name,
        s = if tasks < n { "s (a shard of the campaign)" } else { "" },
        out = out.display(),
        last = tasks - 1,
        logs = logs.display(),
        cpus = if o.multiprocess { 2 } else { 1 },
    );
    for arg in &o.sbatch_args {
        script.push_str(&format!("#SBATCH {arg}\n"));
    }
    let mut command = vec![shell_quote(&exe.display().to_string()), "campaign".into(), "run".into()];
    command.extend(c.file_args().iter().map(|a| shell_quote(a)));
    command.extend(["--out".into(), shell_quote(&out.display().to_string())]);
    if tasks < n {
        command.push(format!("--shard \"$SLURM_ARRAY_TASK_ID/{tasks}\""));
    }
    if o.multiprocess {
        command.push("--multiprocess".into());
    }
    script.push_str(&format!("set -euo pipefail\nexec {}\n", command.join(" ")));
    (script, tasks)
}

/// The Kubernetes indexed Job whose pods each fly one run of `c` (`JOB_COMPLETION_INDEX`) into
/// the volume `claim` mounted at `out` (absolute), from `image`, `parallel` at a time.
pub fn k8s_manifest(c: &Campaign, out: &Path, image: &str, parallel: u64, claim: &str) -> String {
    let json = |s: &str| serde_json::to_string(s).unwrap_or_default();
    let job = format!("qb-{}", c.name.to_lowercase().replace('_', "-"));
    format!(
        "# The campaign `{name}` ({n} runs) as a Kubernetes indexed Job, written by `quadbench campaign k8s`.\n\
         # Each pod flies run $JOB_COMPLETION_INDEX into the volume at {out}; collect there with\n\
         # `quadbench campaign collect {out}`. Apply with: kubectl apply -f campaign-job.yaml\n\
         apiVersion: batch/v1\n\
         kind: Job\n\
         metadata:\n  name: {job}\n\
         spec:\n  completionMode: Indexed\n  completions: {n}\n  parallelism: {parallel}\n  backoffLimitPerIndex: 2\n\
         \x20 template:\n    spec:\n      restartPolicy: Never\n      containers:\n\
         \x20       - name: run\n          image: {image}\n\
         \x20         command: [\"quadbench\", \"campaign\", \"run\", {file}, \"--out\", {outj}]\n\
         \x20         resources:\n            requests:\n              cpu: \"1\"\n\
         \x20         volumeMounts:\n            - name: results\n              mountPath: {outj}\n\
         \x20     volumes:\n        - name: results\n          persistentVolumeClaim:\n            claimName: {claim}\n",
        name = c.name,
        n = c.len(),
        out = out.display(),
        image = json(image),
        file = c.file_args().iter().map(|a| json(a)).collect::<Vec<_>>().join(", "),
        outj = json(&out.display().to_string()),
        claim = json(claim),
    )
}
