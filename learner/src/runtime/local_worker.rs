//! Where the env workers are: local processes this learner starts and stops, or running
//! workers named by address (`fleet` follows a name's replicas).

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::Arc;
use std::time::Duration;

use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::{Child, Command};
use tokio::sync::Mutex;
use tracing::{info, warn};

use crate::config::RunConfig;
use crate::error::{LearnerError, Result};
use crate::runtime::run_dir::{RunDir, WorkerLogs};

/// How long a spawned worker may take to print its port. Importing MuJoCo and torch takes
/// ~10 s on an idle machine; a niced worker beside two training runs took over 120 s.
const WORKER_START_TIMEOUT: Duration = Duration::from_secs(300);

/// The Python interpreter that runs `python -m envserver`: `$VACM_PYTHON`, else the
/// repository's `.venv`, else `python3` on the PATH.
pub fn python() -> PathBuf {
    if let Some(path) = std::env::var_os("VACM_PYTHON") {
        return path.into();
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python");
    if venv.exists() {
        return venv;
    }
    "python3".into()
}

/// What a local worker runs.
#[derive(Clone, Debug)]
pub struct WorkerCommand {
    pub env: String,
    pub num_envs: usize,
    /// KEY=VALUE gymnasium.make options.
    pub options: Vec<String>,
    /// Folder for the workers' logs.
    pub log_dir: PathBuf,
}

impl WorkerCommand {
    /// Workers of a run's env with its env options, then `extra` options (they win), with
    /// `num_envs` envs each (default: the run's envs per worker), logging into `job`'s folder.
    pub fn for_run(
        run: &RunDir,
        config: &RunConfig,
        num_envs: Option<usize>,
        extra: &[String],
        job: WorkerLogs,
    ) -> Self {
        Self {
            env: config.env.clone(),
            num_envs: num_envs.unwrap_or(config.envs_per_worker),
            options: config.env_options.iter().chain(extra).cloned().collect(),
            log_dir: run.worker_logs(job),
        }
    }

    /// With a command's `--out` (`Some`), its workers log to `OUT.workers/` beside that
    /// output instead, so that the run folder (a kept run, say) is only read.
    pub fn logging_beside(mut self, out: Option<&Path>) -> Self {
        if let Some(out) = out {
            self.log_dir = out.with_extension("workers");
        }
        self
    }
}

/// The local workers of one job (training, `vacm eval`, `vacm saliency`). `run` stops them
/// when the job's future ends, however it ends; a guard dropped without that (a panic, a
/// cancelled task) still kills them (`kill_on_drop`), and they die with the learner's
/// process (`PR_SET_PDEATHSIG`).
#[derive(Default)]
pub struct LocalWorkers {
    workers: Vec<Arc<LocalWorker>>,
}

impl LocalWorkers {
    /// No local workers: the job uses running ones.
    pub fn none() -> Self {
        Self::default()
    }

    /// `count` workers of `command`, started side by side.
    pub async fn start(command: &WorkerCommand, count: usize) -> Result<Self> {
        let started = futures::future::join_all(
            (0..count).map(|index| LocalWorker::start(command.clone(), index)),
        )
        .await;
        let mut workers = Self::none();
        for worker in started {
            match worker {
                Ok(worker) => workers.workers.push(Arc::new(worker)),
                Err(e) => {
                    workers.stop().await;
                    return Err(e);
                }
            }
        }
        Ok(workers)
    }

    pub fn addresses(&self) -> Vec<String> {
        self.workers.iter().map(|w| w.address.clone()).collect()
    }

    /// Worker `index`, to restart when its slot's actor finds it gone.
    pub fn get(&self, index: usize) -> Option<Arc<LocalWorker>> {
        self.workers.get(index).cloned()
    }

    /// Runs `job` while the workers serve, then stops them.
    pub async fn run<T>(self, job: impl std::future::Future<Output = T>) -> T {
        let result = job.await;
        self.stop().await;
        result
    }

    pub async fn stop(self) {
        futures::future::join_all(self.workers.iter().map(|w| w.stop())).await;
    }
}

/// One local env-server process, restarted on the same port if it dies.
pub struct LocalWorker {
    pub index: usize,
    pub address: String,
    port: u16,
    command: WorkerCommand,
    child: Arc<Mutex<Option<Child>>>,
}

async fn spawn(command: &WorkerCommand, index: usize, port: u16) -> Result<(Child, u16)> {
    std::fs::create_dir_all(&command.log_dir)?;
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(command.log_dir.join(format!("worker-{index}.log")))?;
    let mut cmd = Command::new(python());
    cmd.args(["-m", "envserver", "serve", "--env", &command.env])
        .args(["--num-envs", &command.num_envs.to_string()])
        .args(["--port", &port.to_string(), "--bind", "127.0.0.1"]);
    for option in &command.options {
        cmd.args(["-o", option]);
    }
    cmd.stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(log)
        .kill_on_drop(true);
    // The worker dies with the learner, however the learner ends.
    unsafe {
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            Ok(())
        });
    }
    let mut child = cmd.spawn().map_err(|e| LearnerError::Worker {
        address: format!("local worker {index}"),
        message: format!("cannot start {}: {e}", python().display()),
    })?;
    let stdout = child.stdout.take().expect("piped stdout");
    let mut line = String::new();
    let read = tokio::time::timeout(
        WORKER_START_TIMEOUT,
        BufReader::new(stdout).read_line(&mut line),
    )
    .await;
    let failed = |message: String| LearnerError::Worker {
        address: format!("local worker {index}"),
        message,
    };
    match read {
        Ok(Ok(n)) if n > 0 => {}
        outcome => {
            let _ = child.kill().await;
            // A worker that exits early and one that is merely slow (a loaded or niced
            // machine imports MuJoCo slowly) need different fixes: say which it was.
            let why = match outcome {
                Err(_) => format!(
                    "did not report its port within {} s (a busy machine starts workers slowly)",
                    WORKER_START_TIMEOUT.as_secs()
                ),
                _ => "exited before reporting its port".to_string(),
            };
            return Err(failed(format!(
                "{why}; see {}",
                command
                    .log_dir
                    .join(format!("worker-{index}.log"))
                    .display()
            )));
        }
    }
    let bound = line
        .trim()
        .rsplit(':')
        .next()
        .and_then(|p| p.parse::<u16>().ok())
        .filter(|_| line.starts_with("listening on "))
        .ok_or_else(|| failed(format!("unexpected first line {line:?}")))?;
    Ok((child, bound))
}

impl LocalWorker {
    pub async fn start(command: WorkerCommand, index: usize) -> Result<Self> {
        let (child, port) = spawn(&command, index, 0).await?;
        let address = format!("127.0.0.1:{port}");
        info!(index, %address, "local env worker started");
        Ok(Self {
            index,
            address,
            port,
            command,
            child: Arc::new(Mutex::new(Some(child))),
        })
    }

    /// Restarts the process on its port if it has exited; true if it is running now.
    pub async fn ensure_running(&self) -> bool {
        let mut guard = self.child.lock().await;
        if let Some(child) = guard.as_mut() {
            match child.try_wait() {
                Ok(None) => return true,
                Ok(Some(status)) => {
                    warn!(index = self.index, %status, "local env worker exited; restarting")
                }
                Err(e) => warn!(index = self.index, error = %e, "cannot poll local env worker"),
            }
        }
        match spawn(&self.command, self.index, self.port).await {
            Ok((child, _)) => {
                *guard = Some(child);
                info!(index = self.index, address = %self.address, "local env worker restarted");
                true
            }
            Err(e) => {
                warn!(index = self.index, error = %e, "restart failed");
                *guard = None;
                false
            }
        }
    }

    /// SIGTERM, then SIGKILL after 5 s.
    pub async fn stop(&self) {
        let mut guard = self.child.lock().await;
        if let Some(mut child) = guard.take() {
            if let Some(pid) = child.id() {
                unsafe {
                    libc::kill(pid as i32, libc::SIGTERM);
                }
            }
            if tokio::time::timeout(Duration::from_secs(5), child.wait())
                .await
                .is_err()
            {
                let _ = child.kill().await;
            }
        }
    }
}
