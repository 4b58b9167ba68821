//! The learning curve as TensorBoard scalars: `tb/events.out.tfevents.<secs>.<host>` in the
//! run folder, one scalar per `metrics.csv` column (same names), at step = environment steps,
//! so TensorBoard, W&B's TensorBoard sync and CleanRL-style tuners read a run as any RL run.
//!
//! Written by hand, not with a crate: the event file is a TFRecord stream of `Event` protobuf
//! messages, and scalars need three messages of two or three fields each (about forty lines
//! here). The crates that write it (`tensorboard-rs`, unmaintained since 2022, and
//! `syntaxdot-summary`) bring an older `prost`/`protobuf` and image codecs into the build.
//! The CRC is the `crc` crate's CRC-32C.
//!
//! The format (tensorflow/core/lib/io/record_writer.cc, tensorflow/core/util/event.proto):
//! each record is `u64 len | u32 masked_crc(len) | data | u32 masked_crc(data)`, little
//! endian, where `masked_crc(x) = ((c >> 15) | (c << 17)) + 0xa282ead8` of `c = crc32c(x)`.
//! `Event { double wall_time = 1; int64 step = 2; string file_version = 3; Summary summary = 5 }`,
//! `Summary { repeated Value value = 1 }`, `Value { string tag = 1; float simple_value = 2 }`.

use std::fs::File;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use crate::checkpoint::io;
use crate::Result;

const CRC32C: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);

fn masked_crc(bytes: &[u8]) -> u32 {
    let c = CRC32C.checksum(bytes);
    c.rotate_right(15).wrapping_add(0xa282_ead8)
}

fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// A length-delimited field (wire type 2).
fn bytes_field(out: &mut Vec<u8>, field: u64, bytes: &[u8]) {
    varint(out, (field << 3) | 2);
    varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

/// An `Event` with its wall time, step and either a file version or a summary.
fn event(
    wall_time: f64,
    step: u64,
    file_version: Option<&str>,
    scalars: &[(&str, f32)],
) -> Vec<u8> {
    let mut e = Vec::new();
    varint(&mut e, (1 << 3) | 1); // wall_time: double, wire type 1 (64-bit)
    e.extend_from_slice(&wall_time.to_le_bytes());
    varint(&mut e, 2 << 3); // step: int64, wire type 0 (varint)
    varint(&mut e, step);
    if let Some(version) = file_version {
        bytes_field(&mut e, 3, version.as_bytes());
    }
    if !scalars.is_empty() {
        let mut summary = Vec::new();
        for (tag, value) in scalars {
            let mut v = Vec::new();
            bytes_field(&mut v, 1, tag.as_bytes());
            varint(&mut v, (2 << 3) | 5); // simple_value: float, wire type 5 (32-bit)
            v.extend_from_slice(&value.to_le_bytes());
            bytes_field(&mut summary, 1, &v);
        }
        bytes_field(&mut e, 5, &summary);
    }
    e
}

/// An open event file.
pub struct EventWriter {
    file: File,
    path: PathBuf,
}

impl EventWriter {
    /// A new event file in `dir` (made if missing); a resumed run adds a file beside the
    /// earlier ones, as TensorBoard expects.
    pub fn create(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let now = wall_time();
        let host = std::fs::read_to_string("/etc/hostname")
            .map(|h| h.trim().to_owned())
            .unwrap_or_else(|_| "armprior".into());
        // Two files in one second (a quick resume) must not overwrite each other.
        let mut path = dir.join(format!("events.out.tfevents.{}.{host}", now as u64));
        let mut k = 1;
        while path.exists() {
            path = dir.join(format!("events.out.tfevents.{}.{host}.{k}", now as u64));
            k += 1;
        }
        let file = File::create(&path).map_err(io(&path))?;
        let mut writer = Self { file, path };
        writer.record(&event(now, 0, Some("brain.Event:2"), &[]))?;
        Ok(writer)
    }

    /// One event of `scalars` at `step`, flushed. Non-finite values are left out.
    pub fn scalars(&mut self, step: u64, scalars: &[(&str, f64)]) -> Result<()> {
        let values: Vec<(&str, f32)> = scalars
            .iter()
            .filter(|(_, v)| v.is_finite())
            .map(|&(t, v)| (t, v as f32))
            .collect();
        self.record(&event(wall_time(), step, None, &values))
    }

    fn record(&mut self, data: &[u8]) -> Result<()> {
        let len = (data.len() as u64).to_le_bytes();
        let mut record = Vec::with_capacity(data.len() + 16);
        record.extend_from_slice(&len);
        record.extend_from_slice(&masked_crc(&len).to_le_bytes());
        record.extend_from_slice(data);
        record.extend_from_slice(&masked_crc(data).to_le_bytes());
        self.file
            .write_all(&record)
            .and_then(|()| self.file.flush())
            .map_err(io(&self.path))
    }
}

fn wall_time() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_and_its_mask_match_the_reference_values() {
        // CRC-32C("123456789") = 0xe3069283 (the catalogue's check value).
        assert_eq!(CRC32C.checksum(b"123456789"), 0xe306_9283);
        // Masked: rotate right by 15, add 0xa282ead8:
        // (0xe3069283 >> 15) | (0xe3069283 << 17) = 0x1c60d | 0x25060000 = 0x2507c60d,
        // + 0xa282ead8 = 0xc78ab0e5.
        assert_eq!(masked_crc(b"123456789"), 0xc78a_b0e5);
    }

    #[test]
    fn a_scalar_event_encodes_field_by_field() {
        let e = event(0.0, 300, None, &[("a", 1.0)]);
        #[rustfmt::skip]
        let expected = [
            0x09, 0, 0, 0, 0, 0, 0, 0, 0, // wall_time 0.0
            0x10, 0xac, 0x02,             // step 300 = 0b10_0101100 -> 0xac 0x02
            0x2a, 0x0a,                   // summary, 10 bytes: the value's tag, length, 8 bytes
            0x0a, 0x08,                   // value, 8 bytes: tag field 3, simple_value field 5
            0x0a, 0x01, b'a',             // tag "a"
            0x15, 0x00, 0x00, 0x80, 0x3f, // simple_value 1.0f32
        ];
        assert_eq!(e, expected);
    }
}
