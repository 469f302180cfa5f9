//! Run metrics: `metrics.jsonl` (one JSON object a line) and TensorBoard event files.
//!
//! Each record kind is one struct below, so the schema is the code: a JSONL line holds the
//! record's fields, `kind` and `time` (Unix seconds); TensorBoard tags are `kind/field` for
//! its numeric fields.
//! - `episode` (`EpisodeRecord`): `env_steps`, `return` (sum of eq. 5 rewards), `success`
//!   (mean of eq. 6 over the episode), `worker` (slot), `session` (the slot's Session, 1,
//!   2, ...), `steps` (transitions), `executed_steps` (transitions whose action the env
//!   executed in place of the learner's and reported, a scripted behaviour: the replay
//!   holds the executed one).
//! - `train` (`TrainRecord`, every 100 updates): `env_steps`, `updates`, `critic_loss`,
//!   `actor_loss`, `alpha`, `alpha_loss`, `q_mean`, `entropy` (of the policy, nats),
//!   `critic_grad_norm` (before the clip at `sac.grad_clip`), `auxiliary_loss` (MSE of the
//!   privileged-state head, `sac.auxiliary_weight`), `lr_scale` (the share of `actor_lr`
//!   and `critic_lr` in use, `sac.lr_anneal_start`), `env_steps_per_s`, `updates_per_s`,
//!   `learner_wait_share` (of wall time the learner waited for data), `env_wait_share` (of
//!   actor time the envs waited for the learner), `replay` (transitions held).
//! - `eval` (`EvalRecord`): `env_steps`, `success_mean`, `success_std`, `episodes`
//!   (deterministic policy, in-run evaluation seeds). An env that reports no `success`
//!   info (Pendulum, say) is scored by episode return instead: then `success_*` (and
//!   `best.json`'s `success`, `vacm eval`'s table) hold returns; the run log says which.
//! - `reset` (`ResetRecord`, with `sac.reset_every`): `env_steps`, `updates` (the reset
//!   came after this many), `representation` (1 when the encoder and memory were reset
//!   too).
//! - `checkpoint` (`CheckpointRecord`): `env_steps`, `seconds` (the checkpoint took,
//!   the stored replay's sync included), `replay` (transitions it covers),
//!   `replay_disk_bytes` (the stored replay's segment files; 0 without
//!   `run.persist_replay`).
//! - `replay` (`ReplayRecord`, once when a resumed run restored its stored replay):
//!   `env_steps`, `episodes`, `transitions`, `dropped` (episodes lost to damaged
//!   segments), `seconds` (the restore took).
//! - `worker` (`WorkerRecord`): `worker`, `session`, `event` (`connected`, `dropped`,
//!   `retired`) and its detail: `address`, `dropped` (the error) or `reason`.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

use serde::Serialize;
use serde_json::Value;

use crate::algo::sac::UpdateStats;

use crate::error::Result;
use crate::runtime::run_dir::RunDir;

pub struct Metrics {
    jsonl: BufWriter<File>,
    events: EventWriter,
}

impl Metrics {
    pub fn open(run: &RunDir) -> Result<Self> {
        let jsonl = OpenOptions::new()
            .create(true)
            .append(true)
            .open(run.metrics())?;
        let events = EventWriter::create(&run.tensorboard())?;
        Ok(Self {
            jsonl: BufWriter::new(jsonl),
            events,
        })
    }

    /// Writes one record; its numeric fields also go to TensorBoard at its env step.
    pub fn write<R: Record>(&mut self, record: &R) -> Result<()> {
        let Ok(Value::Object(fields)) = serde_json::to_value(record) else {
            unreachable!("a record serialises to a JSON object");
        };
        let step = record.env_steps();
        let mut line = serde_json::Map::new();
        line.insert("kind".into(), R::KIND.into());
        line.insert("time".into(), now().into());
        for (key, value) in &fields {
            if let Some(number) = value.as_f64() {
                if key != "env_steps" {
                    self.events
                        .scalar(&format!("{}/{key}", R::KIND), step, number as f32)?;
                }
            }
        }
        line.extend(fields);
        writeln!(self.jsonl, "{}", Value::Object(line))?;
        // A record is on disk when it is written: people tail this file, and tests read it.
        self.jsonl.flush()?;
        Ok(())
    }

    pub fn flush(&mut self) -> Result<()> {
        self.jsonl.flush()?;
        self.events.flush()
    }
}

/// A kind of `metrics.jsonl` record.
pub trait Record: Serialize {
    const KIND: &'static str;
    /// The env step it is recorded at (TensorBoard's step).
    fn env_steps(&self) -> u64;
}

macro_rules! record {
    ($name:ident, $kind:literal) => {
        impl Record for $name {
            const KIND: &'static str = $kind;
            fn env_steps(&self) -> u64 {
                self.env_steps
            }
        }
    };
}

/// A finished training episode.
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeRecord {
    pub env_steps: u64,
    #[serde(rename = "return")]
    pub ret: f64,
    pub success: f64,
    pub worker: usize,
    pub session: u64,
    pub steps: usize,
    pub executed_steps: usize,
}
record!(EpisodeRecord, "episode");

/// The last update's statistics and the run's rates.
#[derive(Clone, Debug, Serialize)]
pub struct TrainRecord {
    pub env_steps: u64,
    pub updates: u64,
    #[serde(flatten)]
    pub stats: UpdateStats,
    pub env_steps_per_s: f64,
    pub updates_per_s: f64,
    pub learner_wait_share: f64,
    pub env_wait_share: f64,
    pub replay: usize,
}
record!(TrainRecord, "train");

/// An in-run evaluation round.
#[derive(Clone, Debug, Serialize)]
pub struct EvalRecord {
    pub env_steps: u64,
    pub success_mean: f64,
    pub success_std: f64,
    pub episodes: usize,
}
record!(EvalRecord, "eval");

/// The networks were reset (`sac.reset_every`).
#[derive(Clone, Debug, Serialize)]
pub struct ResetRecord {
    pub env_steps: u64,
    pub updates: u64,
    pub representation: bool,
}
record!(ResetRecord, "reset");

/// A checkpoint was written.
#[derive(Clone, Debug, Serialize)]
pub struct CheckpointRecord {
    pub env_steps: u64,
    pub seconds: f64,
    pub replay: usize,
    pub replay_disk_bytes: u64,
}
record!(CheckpointRecord, "checkpoint");

/// A resumed run's stored replay came back.
#[derive(Clone, Debug, Serialize)]
pub struct ReplayRecord {
    pub env_steps: u64,
    pub episodes: usize,
    pub transitions: usize,
    pub dropped: u64,
    pub seconds: f64,
}
record!(ReplayRecord, "replay");

/// A worker slot's Session began or ended.
#[derive(Clone, Debug, Default, Serialize)]
pub struct WorkerRecord {
    pub env_steps: u64,
    pub worker: usize,
    pub session: u64,
    pub event: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub address: Option<String>,
    /// The error that ended the Session.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dropped: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}
record!(WorkerRecord, "worker");

fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

// TensorBoard's Event and Summary messages (tensorflow/core/util/event.proto), the fields
// scalars need. A oneof on the wire is the same as these optional fields.
#[derive(Clone, PartialEq, prost::Message)]
pub struct Event {
    #[prost(double, tag = "1")]
    pub wall_time: f64,
    #[prost(int64, tag = "2")]
    pub step: i64,
    #[prost(string, optional, tag = "3")]
    pub file_version: Option<String>,
    #[prost(message, optional, tag = "5")]
    pub summary: Option<Summary>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct Summary {
    #[prost(message, repeated, tag = "1")]
    pub value: Vec<SummaryValue>,
}

#[derive(Clone, PartialEq, prost::Message)]
pub struct SummaryValue {
    #[prost(string, tag = "1")]
    pub tag: String,
    #[prost(float, optional, tag = "2")]
    pub simple_value: Option<f32>,
}

fn masked_crc(data: &[u8]) -> u32 {
    // CRC-32C (Castagnoli), as TFRecord frames use it.
    let crc = crc32c::crc32c(data);
    (crc.rotate_right(15)).wrapping_add(0xA282_EAD8)
}

/// An `events.out.tfevents.*` file of TFRecord-framed Event messages.
pub struct EventWriter {
    file: BufWriter<File>,
}

impl EventWriter {
    pub fn create(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir)?;
        let host = std::env::var("HOSTNAME").unwrap_or_else(|_| "vacm".into());
        let name = format!(
            "events.out.tfevents.{}.{host}.{}",
            now() as u64,
            std::process::id()
        );
        let mut writer = Self {
            file: BufWriter::new(File::create(dir.join(name))?),
        };
        writer.event(&Event {
            wall_time: now(),
            step: 0,
            file_version: Some("brain.Event:2".into()),
            summary: None,
        })?;
        Ok(writer)
    }

    fn event(&mut self, event: &Event) -> Result<()> {
        use prost::Message;
        let data = event.encode_to_vec();
        let length = (data.len() as u64).to_le_bytes();
        self.file.write_all(&length)?;
        self.file.write_all(&masked_crc(&length).to_le_bytes())?;
        self.file.write_all(&data)?;
        self.file.write_all(&masked_crc(&data).to_le_bytes())?;
        Ok(())
    }

    pub fn scalar(&mut self, tag: &str, step: u64, value: f32) -> Result<()> {
        let summary = Summary {
            value: vec![SummaryValue {
                tag: tag.into(),
                simple_value: Some(value),
            }],
        };
        self.event(&Event {
            wall_time: now(),
            step: step as i64,
            file_version: None,
            summary: Some(summary),
        })
    }

    pub fn flush(&mut self) -> Result<()> {
        self.file.flush()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn event_file_frames_read_back() {
        use prost::Message;
        let dir = std::env::temp_dir().join(format!("vacm-tb-{}", std::process::id()));
        let mut writer = EventWriter::create(&dir).unwrap();
        writer.scalar("train/alpha", 7, 0.25).unwrap();
        writer.flush().unwrap();
        let path = std::fs::read_dir(&dir)
            .unwrap()
            .next()
            .unwrap()
            .unwrap()
            .path();
        let bytes = std::fs::read(path).unwrap();
        let mut events = vec![];
        let mut at = 0;
        while at < bytes.len() {
            let length = u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) as usize;
            assert_eq!(
                u32::from_le_bytes(bytes[at + 8..at + 12].try_into().unwrap()),
                masked_crc(&bytes[at..at + 8])
            );
            let data = &bytes[at + 12..at + 12 + length];
            assert_eq!(
                u32::from_le_bytes(
                    bytes[at + 12 + length..at + 16 + length]
                        .try_into()
                        .unwrap()
                ),
                masked_crc(data)
            );
            events.push(Event::decode(data).unwrap());
            at += 16 + length;
        }
        assert_eq!(events[0].file_version.as_deref(), Some("brain.Event:2"));
        let value = &events[1].summary.as_ref().unwrap().value[0];
        assert_eq!(
            (value.tag.as_str(), value.simple_value, events[1].step),
            ("train/alpha", Some(0.25), 7)
        );
        std::fs::remove_dir_all(dir).unwrap();
    }
}
