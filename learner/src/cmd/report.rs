//! `vacm report`: the reproduction as one static HTML page, built by
//! `python -m vacm_analysis report` (Table I beside the paper's, statistics, curves,
//! saliency, configs).

use std::path::PathBuf;

use clap::Args;

use crate::error::{LearnerError, Result};
use crate::runtime::local_worker::python;

#[derive(Args, Debug)]
pub struct ReportArgs {
    /// Table I's folder (`vacm reproduce --out`).
    #[arg(long, default_value = "results/table1")]
    pub results: PathBuf,
    /// The kept runs (`vacm reproduce --keep`).
    #[arg(long, default_value = "results/runs")]
    pub runs: PathBuf,
    /// Saliency strips and GIFs (`vacm saliency --out`).
    #[arg(long, default_value = "results/saliency")]
    pub saliency: PathBuf,
    #[arg(long, default_value = "report")]
    pub out: PathBuf,
}

/// Runs the page's builder with these folders.
pub fn run(args: ReportArgs) -> Result<()> {
    let status = std::process::Command::new(python())
        .args(["-m", "vacm_analysis", "report", "--results"])
        .arg(&args.results)
        .arg("--runs")
        .arg(&args.runs)
        .arg("--saliency")
        .arg(&args.saliency)
        .arg("--out")
        .arg(&args.out)
        .status()?;
    if !status.success() {
        return Err(LearnerError::Config(format!(
            "python -m vacm_analysis report failed ({status})"
        )));
    }
    Ok(())
}
