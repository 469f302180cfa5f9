//! Run metrics: `metrics.jsonl` (one JSON object a line) and TensorBoard event files.
//!
//! Metric names (JSONL `kind` and fields; TensorBoard tags are `kind/field`):
//! - `episode`: `env_steps`, `return` (sum of eq. 5 rewards), `success` (mean of eq. 6 over
//!   the episode), `worker`.
//! - `train`: `env_steps`, `updates`, `critic_loss`, `actor_loss`, `alpha`, `alpha_loss`,
//!   `q_mean`, `entropy` (of the policy, nats), `critic_grad_norm`, `auxiliary_loss` (MSE of the
//!   privileged-state head, `sac.auxiliary_weight`), `env_steps_per_s`,
//!   `updates_per_s`, `learner_wait_share` (of wall time the learner waited for data),
//!   `env_wait_share` (of actor time the envs waited for the learner), `replay`.
//! - `eval`: `env_steps`, `success_mean`, `success_std`, `episodes` (deterministic policy).

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

use serde_json::{Map, Value};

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

    /// Writes one record; numeric fields also go to TensorBoard at `step`.
    pub fn write(&mut self, kind: &str, step: u64, fields: Map<String, Value>) -> Result<()> {
        let mut record = Map::new();
        record.insert("kind".into(), kind.into());
        record.insert("time".into(), now().into());
        for (key, value) in &fields {
            if let Some(number) = value.as_f64() {
                if key != "env_steps" {
                    self.events
                        .scalar(&format!("{kind}/{key}"), step, number as f32)?;
                }
            }
        }
        record.extend(fields);
        writeln!(self.jsonl, "{}", Value::Object(record))?;
        // A record is on disk when it is written: people tail this file, and tests read it.
        self.jsonl.flush()?;
        Ok(())
    }

    pub fn flush(&mut self) -> Result<()> {
        self.jsonl.flush()?;
        self.events.flush()
    }
}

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
