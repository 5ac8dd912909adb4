//! `campaign slurm` and `campaign k8s`: the job `orchestrator::campaign::jobs` writes for a
//! cluster's own scheduler, saved into the campaign folder and, for Slurm, submitted if asked.

use std::path::Path;
use std::process::{Command, ExitCode};

use anyhow::{Context, Result, bail};
use orchestrator::campaign::jobs::SlurmOptions;
use orchestrator::campaign::{self, Campaign, store};

use super::absolute;

/// `quadbench campaign slurm`: writes `DIR/campaign.sbatch`, and submits it if asked.
pub fn slurm(c: &Campaign, out: &Path, o: &SlurmOptions) -> Result<ExitCode> {
    let out = absolute(out)?;
    store::write_manifest(&out, c).map_err(anyhow::Error::msg)?;
    let n = c.len();
    let exe = std::env::current_exe().context("cannot find the quadbench executable")?;
    let logs = out.join("slurm");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    let (script, tasks) = campaign::jobs::slurm_script(c, &out, &logs, &exe, o);
    let path = out.join("campaign.sbatch");
    store::write_atomic(&path, script.as_bytes()).with_context(|| format!("cannot write {}", path.display()))?;
    println!("wrote {} ({tasks} array tasks for {n} runs)", path.display());
    if !o.submit {
        println!("submit with: sbatch {}", path.display());
        return Ok(ExitCode::SUCCESS);
    }
    let mut sbatch = Command::new("sbatch");
    sbatch.arg("--parsable");
    if o.wait {
        sbatch.arg("--wait");
    }
    let result = sbatch.arg(&path).output().context("cannot run sbatch (is Slurm installed and on PATH?)")?;
    let stdout = String::from_utf8_lossy(&result.stdout);
    let job = stdout.trim().split(';').next().unwrap_or_default().to_string();
    if !result.status.success() {
        bail!(
            "sbatch {} failed ({}): {}{}",
            path.display(),
            result.status,
            String::from_utf8_lossy(&result.stderr).trim(),
            if job.is_empty() { String::new() } else { format!(" (job {job})") }
        );
    }
    println!("submitted job {job}{}", if o.wait { ", all its tasks ended" } else { "" });
    println!("collect with: quadbench campaign collect {}", out.display());
    Ok(ExitCode::SUCCESS)
}

/// `quadbench campaign k8s`: writes `DIR/campaign-job.yaml`, a Kubernetes indexed Job whose
/// pods each fly one run (`JOB_COMPLETION_INDEX`) into a shared volume.
pub fn k8s(c: &Campaign, out: &Path, image: &str, parallel: u64, claim: &str) -> Result<ExitCode> {
    let out = absolute(out)?;
    store::write_manifest(&out, c).map_err(anyhow::Error::msg)?;
    let manifest = campaign::jobs::k8s_manifest(c, &out, image, parallel, claim);
    let path = out.join("campaign-job.yaml");
    store::write_atomic(&path, manifest.as_bytes()).with_context(|| format!("cannot write {}", path.display()))?;
    println!("wrote {} ({} completions, {parallel} at a time)", path.display(), c.len());
    Ok(ExitCode::SUCCESS)
}
