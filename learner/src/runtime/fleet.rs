//! The run's env workers as they come and go: one actor task per worker slot, and, when
//! the workers are named by one DNS name (a compose or swarm service), a watcher that
//! re-resolves the name, starts an actor for every healthy replica that appears and
//! retires the actor of every replica that leaves, while training goes on.
//!
//! A slot is a worker's place in the run: its index names it in metrics and seeds its
//! env resets (`rng::Purpose::TrainingResets`). A replica that leaves and comes back at the
//! same address gets its old slot back and goes on with that slot's seeds.

use std::collections::BTreeSet;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::task::JoinHandle;
use tracing::{info, warn};

use crate::envclient;
use crate::error::{LearnerError, Result};
use crate::runtime::actor::{self, ActorContext, ActorMessage, ActorTemplate};
use crate::runtime::coordination::Coordination;
use crate::runtime::local_worker::LocalWorker;

struct Slot {
    address: String,
    task: Option<JoinHandle<()>>,
    sessions: Arc<AtomicU64>,
}

/// The actors of a run, by slot.
pub struct Fleet {
    template: ActorTemplate,
    slots: Vec<Slot>,
}

impl Fleet {
    pub fn new(template: ActorTemplate) -> Self {
        Self {
            template,
            slots: vec![],
        }
    }

    /// Starts an actor for `address`: on the slot it had before, or on a new slot.
    pub fn start(&mut self, address: &str, local: Option<Arc<LocalWorker>>) -> usize {
        let worker = match self.slots.iter().position(|s| s.address == address) {
            Some(worker) => worker,
            None => {
                self.slots.push(Slot {
                    address: address.into(),
                    task: None,
                    sessions: Arc::new(AtomicU64::new(0)),
                });
                self.slots.len() - 1
            }
        };
        if self.slots[worker].task.is_some() {
            return worker;
        }
        let resets = self.template.coordination.reset_counter(worker);
        let task = tokio::spawn(actor::run(ActorContext {
            common: self.template.clone(),
            worker,
            address: address.into(),
            local,
            resets,
            sessions: self.slots[worker].sessions.clone(),
        }));
        self.slots[worker].task = Some(task);
        self.publish_active();
        info!(worker, address, "env worker joined");
        worker
    }

    /// Stops the actor of slot `worker` (its open episodes are discarded) and tells the
    /// learner, which then no longer waits for its evaluation episodes. The task is
    /// awaited first, so that nothing it sent can reach the learner after `Retired`.
    pub async fn retire(&mut self, worker: usize, why: &str) {
        let Some(task) = self.slots.get_mut(worker).and_then(|s| s.task.take()) else {
            return;
        };
        task.abort();
        let _ = task.await;
        self.publish_active();
        let address = self.slots[worker].address.clone();
        warn!(worker, %address, why, "env worker left; its open episodes are discarded");
        let _ = self.template.messages.send(ActorMessage::Retired {
            worker,
            session: self.slots[worker].sessions.load(Ordering::SeqCst),
            reason: why.into(),
        });
    }

    /// Addresses with a running actor.
    pub fn active_addresses(&self) -> BTreeSet<String> {
        self.slots
            .iter()
            .filter(|s| s.task.is_some())
            .map(|s| s.address.clone())
            .collect()
    }

    fn publish_active(&self) {
        let active = self.slots.iter().filter(|s| s.task.is_some()).count();
        self.template.coordination.set_active_workers(active);
    }

    /// Brings the running actors in line with `resolved`: new healthy addresses join,
    /// addresses no longer resolved leave.
    pub async fn reconcile(&mut self, resolved: &BTreeSet<String>, deadline: Duration) {
        // An actor that ended on its own (a panic) is retired, and started again below.
        let ended: Vec<usize> = (0..self.slots.len())
            .filter(|&w| self.slots[w].task.as_ref().is_some_and(|t| t.is_finished()))
            .collect();
        for worker in ended {
            self.retire(worker, "its actor ended").await;
        }
        let active = self.active_addresses();
        for gone in active.difference(resolved) {
            if let Some(worker) = self.slots.iter().position(|s| &s.address == gone) {
                self.retire(worker, "no longer resolved").await;
            }
        }
        // A short check: a replica that does not answer now is asked again next round.
        let check = deadline.min(Duration::from_secs(5));
        for new in resolved.difference(&active) {
            if self.template.coordination.stopping() {
                return;
            }
            match envclient::health_of(new, check).await {
                Ok(()) => {
                    self.start(new, None);
                }
                Err(e) => info!(address = %new, error = %e, "resolved env worker not healthy yet"),
            }
        }
    }

    /// Re-resolves `name` every `every` until the run stops, reconciling the actors with
    /// what it resolves to. A failed lookup keeps the actors as they are (DNS hiccups
    /// should not cost episodes); a worker that dies is dropped by its actor's deadline
    /// in any case.
    pub async fn watch(&mut self, name: &str, every: Duration, deadline: Duration) {
        let coordination = self.template.coordination.clone();
        while !coordination.stopping() {
            sleep_unless_stopped(&coordination, every).await;
            if coordination.stopping() {
                break;
            }
            match resolve_name(name).await {
                Ok(resolved) => self.reconcile(&resolved, deadline).await,
                Err(e) => warn!(name, error = %e, "cannot re-resolve the env workers' name"),
            }
        }
    }

    /// Returns when the run has been told to stop.
    pub async fn until_stopped(&self) {
        let coordination = &self.template.coordination;
        while !coordination.stopping() {
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    }

    /// Waits (at most 10 s each) for the actors to end; the run has been told to stop.
    pub async fn join(self) {
        for slot in self.slots {
            if let Some(task) = slot.task {
                let _ = tokio::time::timeout(Duration::from_secs(10), task).await;
            }
        }
    }
}

async fn sleep_unless_stopped(coordination: &Coordination, total: Duration) {
    let until = Instant::now() + total;
    while Instant::now() < until && !coordination.stopping() {
        let left = until.saturating_duration_since(Instant::now());
        tokio::time::sleep(left.min(Duration::from_millis(200))).await;
    }
}

/// Every address `name` (HOST:PORT) resolves to.
pub async fn resolve_name(name: &str) -> Result<BTreeSet<String>> {
    let resolved: BTreeSet<String> = tokio::net::lookup_host(name)
        .await
        .map_err(|e| LearnerError::Worker {
            address: name.into(),
            message: format!("cannot resolve: {e}"),
        })?
        .map(|a| a.to_string())
        .collect();
    if resolved.is_empty() {
        return Err(LearnerError::Worker {
            address: name.into(),
            message: "resolves to no address".into(),
        });
    }
    Ok(resolved)
}

/// Whether the env workers are one DNS name to watch (not an IP literal, not a list).
pub fn watched_name(addresses: &[String]) -> Option<&str> {
    let [only] = addresses else { return None };
    let host = only.rsplit_once(':').map_or(only.as_str(), |(h, _)| h);
    let host = host.trim_start_matches('[').trim_end_matches(']');
    (host.parse::<std::net::IpAddr>().is_err()).then_some(only.as_str())
}

/// The workers to start with, once at least one of them is healthy (waiting up to `wait`:
/// workers may start after the learner, as in a swarm, which does not order services): the
/// healthy addresses a single name resolves to, or the whole list given.
pub async fn first_healthy(
    addresses: &[String],
    wait: Duration,
    deadline: Duration,
) -> Result<Vec<String>> {
    let started = Instant::now();
    let mut last_said = Instant::now() - Duration::from_secs(60);
    loop {
        let mut last_error = String::from("no address resolved");
        let candidates: Vec<String> = match watched_name(addresses) {
            Some(name) => match resolve_name(name).await {
                Ok(resolved) => resolved.into_iter().collect(),
                Err(e) => {
                    last_error = e.to_string();
                    vec![]
                }
            },
            None => addresses.to_vec(),
        };
        let mut healthy = vec![];
        for address in &candidates {
            match envclient::health_of(address, deadline.min(Duration::from_secs(5))).await {
                Ok(()) => healthy.push(address.clone()),
                Err(e) => last_error = e.to_string(),
            }
        }
        if !healthy.is_empty() {
            info!(
                workers = healthy.len(),
                of = candidates.len(),
                "env workers healthy"
            );
            // A list is used whole (its actors reconnect to the others with backoff); a
            // name's other replicas join when the watcher finds them healthy.
            return Ok(if watched_name(addresses).is_some() {
                healthy
            } else {
                candidates
            });
        }
        if started.elapsed() >= wait {
            return Err(LearnerError::Worker {
                address: addresses.join(","),
                message: format!(
                    "no healthy env worker after {:.0} s ({last_error})",
                    wait.as_secs_f64()
                ),
            });
        }
        if last_said.elapsed() >= Duration::from_secs(10) {
            info!(addresses = %addresses.join(","), last_error, "waiting for a healthy env worker");
            last_said = Instant::now();
        }
        tokio::time::sleep(Duration::from_secs(1)).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_one_host_name_is_watched() {
        let one = |a: &str| vec![a.to_string()];
        assert_eq!(
            watched_name(&one("envserver:50051")),
            Some("envserver:50051")
        );
        assert_eq!(watched_name(&one("localhost:1")), Some("localhost:1"));
        assert_eq!(watched_name(&one("10.0.0.2:50051")), None);
        assert_eq!(watched_name(&one("[::1]:50051")), None);
        assert_eq!(watched_name(&[]), None);
        assert_eq!(watched_name(&["a:1".to_string(), "b:1".to_string()]), None);
    }

    #[tokio::test]
    async fn a_name_resolves_to_its_addresses_and_a_bad_one_is_an_error() {
        let resolved = resolve_name("localhost:50051").await.unwrap();
        assert!(
            resolved.iter().all(|a| a.ends_with(":50051")),
            "{resolved:?}"
        );
        let error = resolve_name("no-such-host.invalid:1").await.unwrap_err();
        assert!(
            error.to_string().contains("no-such-host.invalid"),
            "{error}"
        );
    }
}
