//! TensorBoard event files (`events.out.tfevents.*`), scalars only: the writer the
//! branch logs use and the reader their tests check it with.
//!
//! No crate that writes them is kept up (`tensorboard-rs` is marked inactive and pulls
//! in protobuf 2 and an image stack), and the subset TensorBoard reads for scalars is
//! small, so it is written here.
//!
//! # The format
//!
//! A file is a sequence of TFRecord records, each
//!
//! ```text
//! u64 LE   length of data
//! u32 LE   masked CRC-32C of the 8 length bytes
//! [u8]     data: one serialised `tensorflow.Event` protocol buffer
//! u32 LE   masked CRC-32C of data
//! ```
//!
//! where `masked(c) = ((c >> 15) | (c << 17)) + 0xa282ead8` (wrapping, 32 bits) and
//! CRC-32C is the Castagnoli polynomial (reflected `0x82f63b78`). The first event of
//! a file carries `file_version = "brain.Event:2"`; every later one a summary of
//! scalars. The protocol-buffer fields written (and read):
//!
//! ```text
//! Event   { double wall_time = 1; int64 step = 2; string file_version = 3;
//!           Summary summary = 5; }
//! Summary { repeated Value value = 1; }
//! Value   { string tag = 1; float simple_value = 2; }
//! ```
//!
//! A reader skips any other field by its wire type, as protocol buffers require.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

/// The `file_version` of the first event, which TensorBoard expects.
pub const FILE_VERSION: &str = "brain.Event:2";

/// CRC-32C (Castagnoli) of `data`.
pub fn crc32c(data: &[u8]) -> u32 {
    const TABLE: [u32; 256] = {
        let mut t = [0u32; 256];
        let mut i = 0;
        while i < 256 {
            let mut c = i as u32;
            let mut k = 0;
            while k < 8 {
                c = if c & 1 != 0 {
                    (c >> 1) ^ 0x82f6_3b78
                } else {
                    c >> 1
                };
                k += 1;
            }
            t[i] = c;
            i += 1;
        }
        t
    };
    let mut crc = !0u32;
    for &b in data {
        crc = TABLE[((crc ^ u32::from(b)) & 0xff) as usize] ^ (crc >> 8);
    }
    !crc
}

/// The TFRecord mask of a CRC.
pub fn masked_crc32c(data: &[u8]) -> u32 {
    let c = crc32c(data);
    c.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// One event as written or read back.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// Seconds since the Unix epoch.
    pub wall_time: f64,
    /// The step (the x axis in TensorBoard).
    pub step: i64,
    /// Set on the first event of a file only.
    pub file_version: Option<String>,
    /// (tag, value) pairs.
    pub scalars: Vec<(String, f32)>,
}

/// Writes scalar events to one `events.out.tfevents.*` file.
#[derive(Debug)]
pub struct EventWriter {
    path: PathBuf,
    file: std::io::BufWriter<std::fs::File>,
}

impl EventWriter {
    /// Creates a new event file in `dir` (which must exist) and writes its version
    /// event.
    pub fn create(dir: &Path) -> std::io::Result<EventWriter> {
        let now = wall_time();
        let path = dir.join(format!("events.out.tfevents.{}.ogr", now as u64));
        let file = std::io::BufWriter::new(std::fs::File::create(&path)?);
        let mut w = EventWriter { path, file };
        w.write(&Event {
            wall_time: now,
            step: 0,
            file_version: Some(FILE_VERSION.into()),
            scalars: Vec::new(),
        })?;
        Ok(w)
    }

    /// The file written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Writes one event of `scalars` at `step`, stamped now, and flushes it so a
    /// running TensorBoard sees it.
    pub fn scalars(&mut self, step: i64, scalars: &[(String, f32)]) -> std::io::Result<()> {
        self.write(&Event {
            wall_time: wall_time(),
            step,
            file_version: None,
            scalars: scalars.to_vec(),
        })
    }

    fn write(&mut self, event: &Event) -> std::io::Result<()> {
        let data = encode_event(event);
        let len = (data.len() as u64).to_le_bytes();
        self.file.write_all(&len)?;
        self.file.write_all(&masked_crc32c(&len).to_le_bytes())?;
        self.file.write_all(&data)?;
        self.file.write_all(&masked_crc32c(&data).to_le_bytes())?;
        self.file.flush()
    }
}

fn wall_time() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

// Protocol-buffer wire types.
const VARINT: u8 = 0;
const FIXED64: u8 = 1;
const LEN: u8 = 2;
const FIXED32: u8 = 5;

fn key(out: &mut Vec<u8>, field: u32, wire: u8) {
    varint(out, u64::from(field << 3 | u32::from(wire)));
}

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn bytes_field(out: &mut Vec<u8>, field: u32, bytes: &[u8]) {
    key(out, field, LEN);
    varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

/// The serialised `Event`.
pub fn encode_event(e: &Event) -> Vec<u8> {
    let mut out = Vec::new();
    key(&mut out, 1, FIXED64);
    out.extend_from_slice(&e.wall_time.to_le_bytes());
    key(&mut out, 2, VARINT);
    varint(&mut out, e.step as u64);
    if let Some(v) = &e.file_version {
        bytes_field(&mut out, 3, v.as_bytes());
    }
    if !e.scalars.is_empty() {
        let mut summary = Vec::new();
        for (tag, v) in &e.scalars {
            let mut value = Vec::new();
            bytes_field(&mut value, 1, tag.as_bytes());
            key(&mut value, 2, FIXED32);
            value.extend_from_slice(&v.to_le_bytes());
            bytes_field(&mut summary, 1, &value);
        }
        bytes_field(&mut out, 5, &summary);
    }
    out
}

/// Why an event file could not be read back.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EventReadError {
    /// The file ends inside a record.
    #[error("record {record} at byte {offset}: the file ends inside it")]
    Truncated {
        /// The record's number (from 0).
        record: usize,
        /// Where it starts.
        offset: usize,
    },
    /// A length or data CRC does not match.
    #[error("record {record} at byte {offset}: the {what} CRC does not match")]
    BadCrc {
        /// The record's number.
        record: usize,
        /// Where it starts.
        offset: usize,
        /// `length` or `data`.
        what: &'static str,
    },
    /// The data is not a valid `Event` of the subset read.
    #[error("record {record} at byte {offset}: not an Event: {why}")]
    BadEvent {
        /// The record's number.
        record: usize,
        /// Where it starts.
        offset: usize,
        /// What is wrong.
        why: &'static str,
    },
}

/// Every event of an event file's bytes, each record's CRCs checked.
pub fn read_events(bytes: &[u8]) -> Result<Vec<Event>, EventReadError> {
    let mut events = Vec::new();
    let mut at = 0;
    while at < bytes.len() {
        let record = events.len();
        let (offset, truncated) = (at, EventReadError::Truncated { record, offset: at });
        let header = bytes.get(at..at + 12).ok_or(truncated.clone())?;
        let (len_bytes, len_crc) = header.split_at(8);
        if masked_crc32c(len_bytes) != u32::from_le_bytes(len_crc.try_into().unwrap_or_default()) {
            return Err(EventReadError::BadCrc {
                record,
                offset,
                what: "length",
            });
        }
        let len = usize::try_from(u64::from_le_bytes(len_bytes.try_into().unwrap_or_default()))
            .map_err(|_| truncated.clone())?;
        let start = at + 12;
        let end = start.checked_add(len).ok_or(truncated.clone())?;
        let data = bytes.get(start..end).ok_or(truncated.clone())?;
        let crc = bytes.get(end..end + 4).ok_or(truncated)?;
        if masked_crc32c(data) != u32::from_le_bytes(crc.try_into().unwrap_or_default()) {
            return Err(EventReadError::BadCrc {
                record,
                offset,
                what: "data",
            });
        }
        events.push(decode_event(data).map_err(|why| EventReadError::BadEvent {
            record,
            offset,
            why,
        })?);
        at = end + 4;
    }
    Ok(events)
}

/// A protocol-buffer message's fields, one at a time.
struct Fields<'a> {
    data: &'a [u8],
}

enum FieldValue<'a> {
    Varint(u64),
    Fixed64([u8; 8]),
    Fixed32([u8; 4]),
    Bytes(&'a [u8]),
}

impl<'a> Fields<'a> {
    fn read_varint(&mut self) -> Result<u64, &'static str> {
        let mut v = 0u64;
        for shift in (0..64).step_by(7) {
            let (&b, rest) = self.data.split_first().ok_or("a varint is cut off")?;
            self.data = rest;
            v |= u64::from(b & 0x7f) << shift;
            if b & 0x80 == 0 {
                return Ok(v);
            }
        }
        Err("a varint is longer than ten bytes")
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], &'static str> {
        if self.data.len() < n {
            return Err("a field is cut off");
        }
        let (head, rest) = self.data.split_at(n);
        self.data = rest;
        Ok(head)
    }

    fn next_field(&mut self) -> Result<Option<(u64, FieldValue<'a>)>, &'static str> {
        if self.data.is_empty() {
            return Ok(None);
        }
        let k = self.read_varint()?;
        let value = match (k & 7) as u8 {
            VARINT => FieldValue::Varint(self.read_varint()?),
            FIXED64 => FieldValue::Fixed64(self.take(8)?.try_into().unwrap_or_default()),
            FIXED32 => FieldValue::Fixed32(self.take(4)?.try_into().unwrap_or_default()),
            LEN => {
                let n = usize::try_from(self.read_varint()?).map_err(|_| "a length is too big")?;
                FieldValue::Bytes(self.take(n)?)
            }
            _ => return Err("an unsupported wire type"),
        };
        Ok(Some((k >> 3, value)))
    }
}

fn decode_event(data: &[u8]) -> Result<Event, &'static str> {
    let mut e = Event {
        wall_time: 0.0,
        step: 0,
        file_version: None,
        scalars: Vec::new(),
    };
    let mut fields = Fields { data };
    while let Some((field, value)) = fields.next_field()? {
        match (field, value) {
            (1, FieldValue::Fixed64(b)) => e.wall_time = f64::from_le_bytes(b),
            (2, FieldValue::Varint(v)) => e.step = v as i64,
            (3, FieldValue::Bytes(b)) => {
                e.file_version = Some(String::from_utf8_lossy(b).into_owned());
            }
            (5, FieldValue::Bytes(b)) => decode_summary(b, &mut e.scalars)?,
            _ => {}
        }
    }
    Ok(e)
}

fn decode_summary(data: &[u8], out: &mut Vec<(String, f32)>) -> Result<(), &'static str> {
    let mut fields = Fields { data };
    while let Some((field, value)) = fields.next_field()? {
        if let (1, FieldValue::Bytes(v)) = (field, value) {
            let (mut tag, mut simple) = (None, None);
            let mut vf = Fields { data: v };
            while let Some((f, x)) = vf.next_field()? {
                match (f, x) {
                    (1, FieldValue::Bytes(t)) => {
                        tag = Some(String::from_utf8_lossy(t).into_owned())
                    }
                    (2, FieldValue::Fixed32(b)) => simple = Some(f32::from_le_bytes(b)),
                    _ => {}
                }
            }
            if let (Some(t), Some(s)) = (tag, simple) {
                out.push((t, s));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_matches_the_published_check_value() {
        // The CRC-32C check value (RFC 3720, appendix B.4's test vectors).
        assert_eq!(crc32c(b"123456789"), 0xe306_9283);
        assert_eq!(crc32c(&[0u8; 32]), 0x8a91_36aa);
    }

    #[test]
    fn events_round_trip_through_a_file() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = EventWriter::create(dir.path()).unwrap();
        w.scalars(
            128,
            &[
                ("train/entropy".into(), 1.5),
                ("rollout/ep_rew_mean".into(), -3.25),
            ],
        )
        .unwrap();
        w.scalars(256, &[("train/entropy".into(), 1.25)]).unwrap();
        let bytes = std::fs::read(w.path()).unwrap();
        let events = read_events(&bytes).unwrap();
        assert_eq!(events.len(), 3);
        assert_eq!(events[0].file_version.as_deref(), Some(FILE_VERSION));
        assert_eq!(
            events[1].scalars,
            vec![
                ("train/entropy".into(), 1.5),
                ("rollout/ep_rew_mean".into(), -3.25)
            ]
        );
        assert_eq!((events[1].step, events[2].step), (128, 256));
        assert!(events[2].wall_time >= events[0].wall_time && events[0].wall_time > 1e9);
    }

    #[test]
    fn a_damaged_file_is_refused_with_the_record_and_what_is_wrong() {
        let mut bytes = Vec::new();
        for step in [1, 2] {
            let data = encode_event(&Event {
                wall_time: 1.0,
                step,
                file_version: None,
                scalars: vec![("x".into(), 1.0)],
            });
            let len = (data.len() as u64).to_le_bytes();
            bytes.extend_from_slice(&len);
            bytes.extend_from_slice(&masked_crc32c(&len).to_le_bytes());
            bytes.extend_from_slice(&data);
            bytes.extend_from_slice(&masked_crc32c(&data).to_le_bytes());
        }
        assert_eq!(read_events(&bytes).unwrap().len(), 2);
        let second = bytes.len() / 2;
        let mut flipped = bytes.clone();
        flipped[second + 14] ^= 1;
        assert_eq!(
            read_events(&flipped),
            Err(EventReadError::BadCrc {
                record: 1,
                offset: second,
                what: "data"
            })
        );
        let mut bad_len = bytes.clone();
        bad_len[0] ^= 1;
        assert!(matches!(
            read_events(&bad_len),
            Err(EventReadError::BadCrc {
                record: 0,
                what: "length",
                ..
            })
        ));
        assert_eq!(
            read_events(&bytes[..bytes.len() - 1]),
            Err(EventReadError::Truncated {
                record: 1,
                offset: second
            })
        );
    }
}
