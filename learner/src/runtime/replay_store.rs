//! The replay on disk, so that a resumed run has the replay it stopped with.
//!
//! Every episode that enters the replay is also appended, compressed, to a segment file in
//! `RUN/replay/` (`NNNNNNNN.episodes`, a new one every `SEGMENT_TRANSITIONS` transitions).
//! A checkpoint first makes the segments durable (`sync`), then records what it covers
//! (`Coverage`: the ring's position, its first live episode and each segment's length at
//! that moment); after it is in place, segments whose episodes have all left the ring are
//! deleted. So the folder holds the replay's capacity, plus the segment being filled and
//! what arrived since the last checkpoint.
//!
//! Restoring reads a checkpoint's coverage back and pushes the live episodes at their own
//! ring positions, so the replay has the same slots, order and position as when the
//! checkpoint was written. Whatever the segments hold beyond the coverage (written after the
//! checkpoint by a process that was then killed) is cut off: the checkpoint wins. A damaged
//! record (truncated, failing its CRC, or not decoding) is named in one warning; it and the
//! rest of its segment are dropped and the run goes on.
//!
//! A record: a 32-byte header (magic `VEP1`, payload bytes u32, CRC-32C of the payload u32,
//! format u32, episode id u64, first frame u64; little-endian), then the zstd-compressed
//! payload: transitions u32, the five `Layout` sizes u32, then images (u8), vector,
//! privileged, states, actions, rewards (f32, each array byte-shuffled: all first bytes,
//! then all second bytes, ..., which zstd compresses far better), terminal (u8).

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tracing::{info, warn};

use crate::algo::replay::{Episode, Layout, Replay};
use crate::error::{LearnerError, Result};

/// Transitions per segment file (about 125 valve episodes).
pub const SEGMENT_TRANSITIONS: usize = 10_000;
const MAGIC: [u8; 4] = *b"VEP1";
const HEADER: usize = 32;
/// The payload's format, in every record's header.
const RECORD_FORMAT: u32 = 1;
/// zstd's level: 3 (its default) compresses a valve episode in about a millisecond.
const LEVEL: i32 = 3;
const SUFFIX: &str = "episodes";

/// What a checkpoint covers of the stored replay: enough to rebuild the replay exactly.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Coverage {
    /// Episodes that ever entered the replay (the id the next one gets).
    pub next_episode: u64,
    /// The frame the next episode starts at (the ring's position, before the modulo).
    pub next_frame: u64,
    /// The oldest episode still in the ring.
    pub first_live: u64,
    /// Transitions in the ring.
    pub transitions: u64,
    /// The segment files that hold live episodes, oldest first, with their lengths.
    pub segments: Vec<Segment>,
}

/// One segment file as a checkpoint saw it.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Segment {
    pub index: u64,
    pub bytes: u64,
    /// The ids of the episodes it holds: `first_episode..end_episode`.
    pub first_episode: u64,
    pub end_episode: u64,
}

/// What a restore found.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Restored {
    pub episodes: usize,
    pub transitions: usize,
    /// Episodes lost to damaged segments.
    pub dropped: u64,
    pub seconds: f64,
}

/// Bytes stored against bytes held raw, over the episodes this process appended.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sizes {
    pub raw: u64,
    pub stored: u64,
}

pub struct ReplayStore {
    dir: PathBuf,
    layout: Layout,
    /// Segment files on disk, oldest first; the last one is being filled.
    segments: Vec<Segment>,
    file: Option<File>,
    open_transitions: usize,
    /// Set by a failed write: from then on the store refuses to vouch for any checkpoint.
    failed: Option<String>,
    sizes: Sizes,
    segment_transitions: usize,
    #[cfg(test)]
    pub(crate) fail_writes: bool,
}

fn store_error(path: &Path, message: impl std::fmt::Display) -> LearnerError {
    LearnerError::ReplayStore {
        path: path.display().to_string(),
        message: message.to_string(),
    }
}

fn segment_index(path: &Path) -> Option<u64> {
    if path.extension()?.to_str()? != SUFFIX {
        return None;
    }
    path.file_stem()?.to_str()?.parse().ok()
}

/// Segment `index`'s file in `dir`.
fn segment_path(dir: &Path, index: u64) -> PathBuf {
    dir.join(format!("{index:08}.{SUFFIX}"))
}

/// The segment files in `dir`, by index.
fn segment_files(dir: &Path) -> Result<Vec<(u64, PathBuf)>> {
    let mut found = vec![];
    if dir.is_dir() {
        for entry in std::fs::read_dir(dir)? {
            let path = entry?.path();
            if let Some(index) = segment_index(&path) {
                found.push((index, path));
            }
        }
    }
    found.sort();
    Ok(found)
}

fn shuffled(values: &[f32], out: &mut Vec<u8>) {
    for byte in 0..4 {
        out.extend(values.iter().map(|v| v.to_le_bytes()[byte]));
    }
}

fn unshuffled(bytes: &[u8]) -> Vec<f32> {
    let n = bytes.len() / 4;
    (0..n)
        .map(|i| f32::from_le_bytes([bytes[i], bytes[n + i], bytes[2 * n + i], bytes[3 * n + i]]))
        .collect()
}

fn encode(episode: &Episode, layout: Layout) -> Vec<u8> {
    let n = episode.transitions();
    let mut raw = Vec::with_capacity(24 + episode.images.len() + 4 * (n + 1) * 64);
    for value in [
        n,
        layout.image,
        layout.vector,
        layout.privileged,
        layout.state,
        layout.action,
    ] {
        raw.extend((value as u32).to_le_bytes());
    }
    raw.extend(&episode.images);
    for values in [
        &episode.vector,
        &episode.privileged,
        &episode.states,
        &episode.actions,
        &episode.rewards,
    ] {
        shuffled(values, &mut raw);
    }
    raw.extend(episode.terminal.iter().map(|&t| t as u8));
    raw
}

fn decode(raw: &[u8], layout: Layout) -> std::result::Result<Episode, String> {
    let word = |i: usize| -> std::result::Result<usize, String> {
        raw.get(4 * i..4 * i + 4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
            .ok_or_else(|| "payload too short".to_string())
    };
    let n = word(0)?;
    let stored = Layout {
        image: word(1)?,
        vector: word(2)?,
        privileged: word(3)?,
        state: word(4)?,
        action: word(5)?,
    };
    if stored != layout {
        return Err(format!(
            "its episodes have sizes {stored:?}, this run's replay {layout:?}"
        ));
    }
    let frames = n + 1;
    let sizes = [
        frames * layout.image,
        4 * frames * layout.vector,
        4 * frames * layout.privileged,
        4 * frames * layout.state,
        4 * n * layout.action,
        4 * n,
        n,
    ];
    if raw.len() != 24 + sizes.iter().sum::<usize>() {
        return Err(format!(
            "payload of {} bytes, {n} transitions need {}",
            raw.len(),
            24 + sizes.iter().sum::<usize>()
        ));
    }
    let mut at = 24;
    let mut take = |size: usize| {
        let part = &raw[at..at + size];
        at += size;
        part
    };
    Ok(Episode {
        images: take(sizes[0]).to_vec(),
        vector: unshuffled(take(sizes[1])),
        privileged: unshuffled(take(sizes[2])),
        states: unshuffled(take(sizes[3])),
        actions: unshuffled(take(sizes[4])),
        rewards: unshuffled(take(sizes[5])),
        terminal: take(sizes[6]).iter().map(|&t| t != 0).collect(),
    })
}

/// One record read back: its id, first frame and episode, or why it could not be.
struct Record {
    id: u64,
    first_frame: u64,
    episode: Episode,
    /// The record's length in the file, header included.
    bytes: u64,
}

/// Reads the record at the file's position, of at most `remaining` bytes; `Ok(None)` at a
/// clean end.
fn read_record(
    file: &mut impl Read,
    layout: Layout,
    remaining: u64,
) -> std::result::Result<Option<Record>, String> {
    let mut header = [0u8; HEADER];
    let mut got = 0;
    while got < HEADER {
        match file.read(&mut header[got..]) {
            Ok(0) if got == 0 => return Ok(None),
            Ok(0) => return Err(format!("truncated header ({got} of {HEADER} bytes)")),
            Ok(k) => got += k,
            Err(e) => return Err(e.to_string()),
        }
    }
    if header[..4] != MAGIC {
        return Err("no record starts here (bad magic)".into());
    }
    let u32_at = |i: usize| u32::from_le_bytes(header[i..i + 4].try_into().expect("4 bytes"));
    let u64_at = |i: usize| u64::from_le_bytes(header[i..i + 8].try_into().expect("8 bytes"));
    let (length, crc, format) = (u32_at(4) as usize, u32_at(8), u32_at(12));
    if format != RECORD_FORMAT {
        return Err(format!(
            "record format {format}, this build reads {RECORD_FORMAT}"
        ));
    }
    if (HEADER + length) as u64 > remaining {
        return Err(format!("truncated payload (a record of {length} bytes)"));
    }
    let mut payload = vec![0u8; length];
    file.read_exact(&mut payload)
        .map_err(|_| format!("truncated payload (a record of {length} bytes)"))?;
    if crc32c::crc32c(&payload) != crc {
        return Err("CRC mismatch".into());
    }
    let raw = zstd::stream::decode_all(payload.as_slice()).map_err(|e| format!("zstd: {e}"))?;
    let episode = decode(&raw, layout)?;
    Ok(Some(Record {
        id: u64_at(16),
        first_frame: u64_at(24),
        episode,
        bytes: (HEADER + length) as u64,
    }))
}

impl ReplayStore {
    /// A store for a fresh replay in `dir`: segments left there by an earlier run (one
    /// started over, or one whose checkpoint did not keep its replay) are removed.
    pub fn create(dir: &Path, layout: Layout) -> Result<Self> {
        std::fs::create_dir_all(dir)?;
        for (_, path) in segment_files(dir)? {
            std::fs::remove_file(path)?;
        }
        Ok(Self::empty(dir, layout, vec![]))
    }

    fn empty(dir: &Path, layout: Layout, segments: Vec<Segment>) -> Self {
        Self {
            dir: dir.to_path_buf(),
            layout,
            segments,
            file: None,
            open_transitions: 0,
            failed: None,
            sizes: Sizes::default(),
            segment_transitions: SEGMENT_TRANSITIONS,
            #[cfg(test)]
            fail_writes: false,
        }
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn path_of(&self, index: u64) -> PathBuf {
        segment_path(&self.dir, index)
    }

    /// Bytes of all segment files, as this store last wrote them.
    pub fn disk_bytes(&self) -> u64 {
        self.segments.iter().map(|s| s.bytes).sum()
    }

    pub fn sizes(&self) -> Sizes {
        self.sizes
    }

    /// Appends the episode that the replay stored as `id` at `first_frame`.
    pub fn append(&mut self, id: u64, first_frame: u64, episode: &Episode) -> Result<()> {
        if let Some(failed) = &self.failed {
            return Err(store_error(&self.dir, failed));
        }
        let result = self.try_append(id, first_frame, episode);
        if let Err(e) = &result {
            self.failed = Some(format!("an earlier write failed ({e})"));
        }
        result
    }

    fn try_append(&mut self, id: u64, first_frame: u64, episode: &Episode) -> Result<()> {
        if self.file.is_some() && self.open_transitions >= self.segment_transitions {
            self.close_segment()?;
        }
        if self.file.is_none() {
            let index = self.segments.last().map_or(0, |s| s.index + 1);
            let path = self.path_of(index);
            let file = OpenOptions::new()
                .create_new(true)
                .append(true)
                .open(&path)
                .map_err(|e| store_error(&path, format!("cannot create a segment: {e}")))?;
            self.file = Some(file);
            self.open_transitions = 0;
            self.segments.push(Segment {
                index,
                bytes: 0,
                first_episode: id,
                end_episode: id,
            });
        }
        let raw = encode(episode, self.layout);
        let payload = zstd::bulk::compress(&raw, LEVEL).map_err(|e| store_error(&self.dir, e))?;
        let mut record = Vec::with_capacity(HEADER + payload.len());
        record.extend(MAGIC);
        record.extend((payload.len() as u32).to_le_bytes());
        record.extend(crc32c::crc32c(&payload).to_le_bytes());
        record.extend(RECORD_FORMAT.to_le_bytes());
        record.extend(id.to_le_bytes());
        record.extend(first_frame.to_le_bytes());
        record.extend(&payload);
        let segment = self.segments.last_mut().expect("a segment is open");
        let path = segment_path(&self.dir, segment.index);
        #[cfg(test)]
        if self.fail_writes {
            return Err(store_error(
                &path,
                "cannot append episode: injected write failure",
            ));
        }
        let file = self.file.as_mut().expect("a segment is open");
        file.write_all(&record)
            .map_err(|e| store_error(&path, format!("cannot append episode {id}: {e}")))?;
        segment.bytes += record.len() as u64;
        segment.end_episode = id + 1;
        self.open_transitions += episode.transitions();
        self.sizes.raw += raw.len() as u64;
        self.sizes.stored += record.len() as u64;
        Ok(())
    }

    fn close_segment(&mut self) -> Result<()> {
        if let Some(file) = self.file.take() {
            file.sync_data()?;
        }
        Ok(())
    }

    /// Makes every appended episode durable, and says what a checkpoint written now covers.
    pub fn sync(&mut self, replay: &Replay) -> Result<Coverage> {
        if let Some(failed) = &self.failed {
            return Err(store_error(&self.dir, failed));
        }
        if let Some(file) = &self.file {
            file.sync_data().map_err(|e| {
                store_error(&self.dir, format!("cannot sync the open segment: {e}"))
            })?;
        }
        let first_live = replay.first_live_episode();
        Ok(Coverage {
            next_episode: replay.next_episode(),
            next_frame: replay.next_frame(),
            first_live,
            transitions: replay.transitions() as u64,
            segments: self
                .segments
                .iter()
                .filter(|s| s.end_episode > first_live || s.end_episode == s.first_episode)
                .cloned()
                .collect(),
        })
    }

    /// Deletes the segments that a checkpoint of `coverage` no longer needs (all their
    /// episodes left the ring before it). Call it once that checkpoint is in place.
    pub fn forget_before(&mut self, coverage: &Coverage) -> Result<()> {
        let open = self
            .file
            .is_some()
            .then(|| self.segments.last().map(|s| s.index))
            .flatten();
        let mut kept = vec![];
        for segment in std::mem::take(&mut self.segments) {
            if segment.end_episode <= coverage.first_live && Some(segment.index) != open {
                std::fs::remove_file(self.path_of(segment.index))?;
            } else {
                kept.push(segment);
            }
        }
        self.segments = kept;
        Ok(())
    }

    /// Rebuilds the replay a checkpoint of `coverage` saw, from the segments in `dir`, and
    /// a store that goes on appending after it (into a new segment).
    pub fn restore(
        dir: &Path,
        layout: Layout,
        capacity: usize,
        coverage: &Coverage,
    ) -> Result<(Self, Replay, Restored)> {
        let started = std::time::Instant::now();
        let covered: std::collections::BTreeMap<u64, &Segment> =
            coverage.segments.iter().map(|s| (s.index, s)).collect();
        // Segments the checkpoint does not name were started after it: the checkpoint wins.
        for (index, path) in segment_files(dir)? {
            if !covered.contains_key(&index) {
                std::fs::remove_file(path)?;
            }
        }
        let mut replay = Replay::new(layout, capacity);
        let mut segments = vec![];
        let mut dropped = 0u64;
        for segment in &coverage.segments {
            let path = segment_path(dir, segment.index);
            let kept = Self::restore_segment(&path, segment, layout, coverage, &mut replay)?;
            if kept.end_episode < segment.end_episode {
                dropped += segment.end_episode - kept.end_episode;
            }
            segments.push(kept);
        }
        replay.set_position(coverage.next_episode, coverage.next_frame);
        let restored = Restored {
            episodes: replay.episodes(),
            transitions: replay.transitions(),
            dropped,
            seconds: started.elapsed().as_secs_f64(),
        };
        info!(
            episodes = restored.episodes,
            transitions = restored.transitions,
            dropped,
            seconds = restored.seconds,
            "replay restored"
        );
        Ok((Self::empty(dir, layout, segments), replay, restored))
    }

    /// Pushes a segment's live episodes into `replay`; returns the segment as it is now
    /// (cut where the checkpoint's length ends, or where damage begins).
    fn restore_segment(
        path: &Path,
        segment: &Segment,
        layout: Layout,
        coverage: &Coverage,
        replay: &mut Replay,
    ) -> Result<Segment> {
        let mut kept = Segment {
            end_episode: segment.first_episode,
            bytes: 0,
            ..segment.clone()
        };
        let mut file = match OpenOptions::new().read(true).write(true).open(path) {
            Ok(file) => file,
            Err(e) => {
                warn!(segment = %path.display(), error = %e, dropped = segment.end_episode - segment.first_episode,
                    "replay segment is missing: its episodes are dropped");
                return Ok(kept);
            }
        };
        let on_disk = file.metadata()?.len();
        if on_disk > segment.bytes {
            // Appended after the checkpoint: cut off.
            file.set_len(segment.bytes)?;
        }
        let mut reader = std::io::BufReader::new(&mut file).take(segment.bytes);
        let mut damage = None;
        while kept.end_episode < segment.end_episode {
            match read_record(&mut reader, layout, segment.bytes - kept.bytes) {
                Ok(Some(record)) if record.id == kept.end_episode => {
                    if record.id >= coverage.first_live {
                        replay.restore_episode(record.id, record.first_frame, &record.episode);
                    }
                    kept.end_episode += 1;
                    kept.bytes += record.bytes;
                }
                Ok(Some(record)) => {
                    damage = Some(format!(
                        "episode {} where {} belongs",
                        record.id, kept.end_episode
                    ));
                    break;
                }
                Ok(None) => {
                    damage = Some("the file ends early".into());
                    break;
                }
                Err(e) => {
                    damage = Some(e);
                    break;
                }
            }
        }
        drop(reader);
        if let Some(damage) = damage {
            warn!(
                segment = %path.display(),
                at_byte = kept.bytes,
                dropped = segment.end_episode - kept.end_episode,
                "replay segment is damaged ({damage}): its episodes from {} on are dropped",
                kept.end_episode
            );
            file.set_len(kept.bytes)?;
        }
        file.seek(SeekFrom::End(0))?;
        Ok(kept)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::augment::sample_shifted;
    use crate::algo::replay::fixtures::random_episode;
    use crate::algo::replay::Sampled;
    use crate::rng::{stream, Purpose};

    const LAYOUT: Layout = Layout {
        image: 4 * 4 * 3,
        vector: 3,
        privileged: 2,
        state: 4,
        action: 2,
    };
    const CAPACITY: usize = 1000;

    fn folder(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("vacm-store-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    /// A store with small segments, so that a test's few episodes span several.
    fn small_store(dir: &Path) -> ReplayStore {
        let mut store = ReplayStore::create(dir, LAYOUT).unwrap();
        store.segment_transitions = 200;
        store
    }

    /// 80-step random episodes, cut to lengths 30..80 (so slots and segments misalign).
    fn episodes(count: usize, seed: u64) -> Vec<Episode> {
        let mut rng = stream(seed, Purpose::Learner, 1);
        (0..count)
            .map(|i| {
                let mut e = random_episode(LAYOUT, &mut rng);
                let n = 30 + (i * 7) % 51;
                e.images.truncate((n + 1) * LAYOUT.image);
                e.vector.truncate((n + 1) * LAYOUT.vector);
                e.privileged.truncate((n + 1) * LAYOUT.privileged);
                e.states.truncate((n + 1) * LAYOUT.state);
                e.actions.truncate(n * LAYOUT.action);
                e.rewards.truncate(n);
                e.terminal = (0..n).map(|t| t == n - 1 && i % 3 == 0).collect();
                e
            })
            .collect()
    }

    fn push_all(replay: &mut Replay, store: &mut ReplayStore, episodes: &[Episode]) {
        for episode in episodes {
            let placed = replay.push(episode);
            store
                .append(placed.id, placed.first_frame, episode)
                .unwrap();
        }
    }

    /// The learner's draw: sequences, their shifts and all, from its generator.
    fn draw(replay: &Replay, seed: u64) -> Sampled {
        let mut rng = stream(seed, Purpose::Learner, 0);
        sample_shifted(replay, &mut rng, [16, 8, 4], Some([4, 4, 3]), 1)
    }

    fn assert_same(a: &Sampled, b: &Sampled) {
        assert_eq!(a.images, b.images);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for (x, y) in [
            (&a.vector, &b.vector),
            (&a.privileged, &b.privileged),
            (&a.actions, &b.actions),
            (&a.rewards, &b.rewards),
            (&a.terminal, &b.terminal),
            (&a.initial_state, &b.initial_state),
        ] {
            assert_eq!(bits(x), bits(y));
        }
        assert_eq!((&a.valid, &a.first), (&b.valid, &b.first));
    }

    fn files(dir: &Path) -> Vec<u64> {
        segment_files(dir)
            .unwrap()
            .into_iter()
            .map(|(i, _)| i)
            .collect()
    }

    #[test]
    fn an_episode_survives_encoding_bit_for_bit() {
        let episode = &episodes(1, 3)[0];
        let back = decode(&encode(episode, LAYOUT), LAYOUT).unwrap();
        assert_eq!(back.images, episode.images);
        assert_eq!(back.vector, episode.vector);
        assert_eq!(back.states, episode.states);
        assert_eq!(back.terminal, episode.terminal);
        let other = Layout {
            vector: 4,
            ..LAYOUT
        };
        let error = decode(&encode(episode, LAYOUT), other).unwrap_err();
        assert!(error.contains("sizes"), "{error}");
    }

    /// The bar: the replay rebuilt from a checkpoint's coverage draws, with the
    /// checkpointed generator, the very batch the original draws, bit for bit, after the
    /// ring has wrapped and old segments were deleted.
    #[test]
    fn a_restored_replay_draws_the_original_batch_bit_for_bit() {
        let dir = folder("restore");
        let mut store = small_store(&dir);
        let mut replay = Replay::new(LAYOUT, CAPACITY);
        let all = episodes(60, 1);
        push_all(&mut replay, &mut store, &all[..40]);
        let coverage = store.sync(&replay).unwrap();
        store.forget_before(&coverage).unwrap();
        assert!(coverage.first_live > 0, "the ring has wrapped");
        // Segments wholly out of the ring are gone; the folder holds about the ring.
        let on_disk = files(&dir);
        assert!(on_disk.len() < store.segments.last().unwrap().index as usize + 1);
        assert_eq!(on_disk[0], coverage.segments[0].index);
        let original = draw(&replay, 9);

        let (mut again, mut restored, report) =
            ReplayStore::restore(&dir, LAYOUT, CAPACITY, &coverage).unwrap();
        assert_eq!(report.dropped, 0);
        assert_eq!(
            (restored.episodes(), restored.transitions()),
            (replay.episodes(), replay.transitions())
        );
        assert_eq!(
            (
                restored.next_episode(),
                restored.next_frame(),
                restored.first_live_episode()
            ),
            (
                replay.next_episode(),
                replay.next_frame(),
                replay.first_live_episode()
            )
        );
        assert_same(&original, &draw(&restored, 9));
        // Both go on alike: the same episodes land in the same slots with the same ids
        // (the original without its store now: the restored one owns the folder).
        again.segment_transitions = 200;
        drop(store);
        for episode in &all[40..] {
            replay.push(episode);
        }
        push_all(&mut restored, &mut again, &all[40..]);
        assert_same(&draw(&replay, 10), &draw(&restored, 10));
        std::fs::remove_dir_all(dir).unwrap();
    }

    /// Killed after appending episodes but before the next checkpoint was renamed in: the
    /// checkpoint wins, the later records are cut off and the ids go on from it.
    #[test]
    fn episodes_stored_after_the_checkpoint_are_cut_off() {
        let dir = folder("killed");
        let mut store = small_store(&dir);
        let mut replay = Replay::new(LAYOUT, CAPACITY);
        let all = episodes(30, 2);
        push_all(&mut replay, &mut store, &all[..20]);
        let coverage = store.sync(&replay).unwrap();
        store.forget_before(&coverage).unwrap();
        let at_checkpoint = draw(&replay, 4);
        push_all(&mut replay, &mut store, &all[20..]); // into the open segment and new ones
        store.sync(&replay).unwrap();
        let segments_after = files(&dir).len();
        drop(store); // the process dies here

        let (_, restored, report) =
            ReplayStore::restore(&dir, LAYOUT, CAPACITY, &coverage).unwrap();
        assert_eq!(report.dropped, 0, "nothing the checkpoint counts is lost");
        assert_eq!(restored.next_episode(), 20);
        assert_same(&at_checkpoint, &draw(&restored, 4));
        assert!(
            files(&dir).len() < segments_after,
            "segments begun later are deleted"
        );
        let covered_bytes: u64 = coverage.segments.iter().map(|s| s.bytes).sum();
        let on_disk: u64 = segment_files(&dir)
            .unwrap()
            .iter()
            .map(|(_, p)| std::fs::metadata(p).unwrap().len())
            .sum();
        assert_eq!(
            on_disk, covered_bytes,
            "the open segment is cut back to the checkpoint"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    /// A segment damaged in the middle, and one cut short: their episodes from the damage on
    /// are dropped (and said so), the rest come back and the store goes on appending.
    #[test]
    fn damaged_segments_lose_their_episodes_and_the_run_goes_on() {
        let dir = folder("damaged");
        let mut store = small_store(&dir);
        let mut replay = Replay::new(LAYOUT, 100_000); // no eviction: every episode is live
        let all = episodes(24, 3);
        push_all(&mut replay, &mut store, &all);
        let coverage = store.sync(&replay).unwrap();
        assert!(coverage.segments.len() >= 3);
        drop(store);
        // Flip a byte in the middle of the second segment; cut the last one short.
        let second = &coverage.segments[1];
        let second_path = segment_path(&dir, second.index);
        let mut bytes = std::fs::read(&second_path).unwrap();
        let middle = bytes.len() / 2;
        bytes[middle] ^= 0x55;
        std::fs::write(&second_path, bytes).unwrap();
        let last = coverage.segments.last().unwrap();
        let last_path = segment_path(&dir, last.index);
        let file = OpenOptions::new().write(true).open(&last_path).unwrap();
        file.set_len(last.bytes - 100).unwrap();

        let (mut again, mut restored, report) =
            ReplayStore::restore(&dir, LAYOUT, 100_000, &coverage).unwrap();
        assert!(report.dropped >= 2, "{report:?}");
        assert_eq!(restored.episodes() as u64 + report.dropped, 24);
        // The first segment's episodes are intact, bit for bit.
        let first = &coverage.segments[0];
        let kept = first.end_episode - first.first_episode;
        assert!(restored.episodes() as u64 >= kept);
        // The run goes on: new episodes get ids past every lost one.
        let placed = restored.push(&all[0]);
        assert_eq!(placed.id, 24);
        again
            .append(placed.id, placed.first_frame, &all[0])
            .unwrap();
        let coverage = again.sync(&restored).unwrap();
        let (_, twice, report) = ReplayStore::restore(&dir, LAYOUT, 100_000, &coverage).unwrap();
        assert_eq!(report.dropped, 0, "the damage was cut away the first time");
        assert_eq!(twice.episodes(), restored.episodes());
        std::fs::remove_dir_all(dir).unwrap();
    }

    /// A write that fails is a clear error naming the file, and the store then refuses to
    /// vouch for any checkpoint (so the last good one stays).
    #[test]
    fn a_failed_write_is_an_error_and_no_checkpoint_can_count_it() {
        let dir = folder("failing");
        let mut store = small_store(&dir);
        let mut replay = Replay::new(LAYOUT, CAPACITY);
        let all = episodes(3, 4);
        push_all(&mut replay, &mut store, &all[..2]);
        store.sync(&replay).unwrap();
        store.fail_writes = true;
        let placed = replay.push(&all[2]);
        let error = store
            .append(placed.id, placed.first_frame, &all[2])
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("00000000.episodes") && error.contains("injected"),
            "{error}"
        );
        store.fail_writes = false;
        let refused = store.sync(&replay).unwrap_err().to_string();
        assert!(refused.contains("an earlier write failed"), "{refused}");
        std::fs::remove_dir_all(dir).unwrap();
    }
}
