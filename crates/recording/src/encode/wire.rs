//! The two wire formats, on the writing side.

use roadtruth_types::Stamp;

/// Writes primitives in one wire format. Message encoders are written once against this.
pub trait WireWriter {
    fn u8(&mut self, v: u8);
    fn u16(&mut self, v: u16);
    fn u32(&mut self, v: u32);
    fn f64(&mut self, v: f64);
    /// A string (ROS1: u32 length + bytes; CDR: u32 length including a NUL + bytes + NUL).
    fn string(&mut self, s: &str);
    /// The element count of a variable-length sequence.
    fn seq_len(&mut self, n: u32);
    /// `std_msgs/Header` (ROS1 with `seq` 0).
    fn header(&mut self, stamp: Stamp, frame_id: &str);
    /// Raw bytes with no length and no alignment (the tail of a `uint8[]`).
    fn raw(&mut self, bytes: &[u8]);

    fn bool(&mut self, v: bool) {
        self.u8(u8::from(v));
    }
    /// A fixed-size run of f64 (no length prefix).
    fn f64s(&mut self, vs: &[f64]) {
        for &v in vs {
            self.f64(v);
        }
    }
    /// A `uint8[]`: count then bytes.
    fn bytes_seq(&mut self, bytes: &[u8]) {
        self.seq_len(bytes.len() as u32);
        self.raw(bytes);
    }
}

fn sec_nsec(stamp: Stamp) -> (i64, u32) {
    let ns = stamp.ns();
    (
        ns.div_euclid(1_000_000_000),
        ns.rem_euclid(1_000_000_000) as u32,
    )
}

/// ROS1 serialization: little endian, packed.
#[derive(Debug, Default)]
pub struct Ros1Writer {
    buf: Vec<u8>,
}

impl Ros1Writer {
    /// The payload.
    #[must_use]
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

impl WireWriter for Ros1Writer {
    fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    fn u16(&mut self, v: u16) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32);
        self.buf.extend_from_slice(s.as_bytes());
    }
    fn seq_len(&mut self, n: u32) {
        self.u32(n);
    }
    fn header(&mut self, stamp: Stamp, frame_id: &str) {
        let (sec, nsec) = sec_nsec(stamp);
        self.u32(0);
        self.u32(sec as u32);
        self.u32(nsec);
        self.string(frame_id);
    }
    fn raw(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }
}

/// CDR (XCDR1, as ROS 2 writes it): a 4-byte encapsulation header, then primitives aligned to
/// their own size relative to the byte after that header.
#[derive(Debug)]
pub struct CdrWriter {
    buf: Vec<u8>,
    big_endian: bool,
}

impl CdrWriter {
    /// CDR_LE, what every ROS 2 recorder on x86 and ARM writes.
    #[must_use]
    pub fn little_endian() -> Self {
        Self {
            buf: vec![0, 1, 0, 0],
            big_endian: false,
        }
    }

    /// CDR_BE, rare but legal.
    #[must_use]
    pub fn big_endian() -> Self {
        Self {
            buf: vec![0, 0, 0, 0],
            big_endian: true,
        }
    }

    /// The payload.
    #[must_use]
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }

    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - 4;
        self.buf.resize(4 + pos.next_multiple_of(n), 0);
    }

    fn put<const N: usize>(&mut self, le: [u8; N], be: [u8; N]) {
        self.align(N);
        self.buf
            .extend_from_slice(if self.big_endian { &be } else { &le });
    }
}

impl WireWriter for CdrWriter {
    fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    fn u16(&mut self, v: u16) {
        self.put(v.to_le_bytes(), v.to_be_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.put(v.to_le_bytes(), v.to_be_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.put(v.to_le_bytes(), v.to_be_bytes());
    }
    fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    fn seq_len(&mut self, n: u32) {
        self.u32(n);
    }
    fn header(&mut self, stamp: Stamp, frame_id: &str) {
        let (sec, nsec) = sec_nsec(stamp);
        self.u32(sec as i32 as u32);
        self.u32(nsec);
        self.string(frame_id);
    }
    fn raw(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdr_aligns_f64_to_eight_bytes_after_the_encapsulation_header() {
        let mut w = CdrWriter::little_endian();
        w.u8(7);
        w.f64(1.0);
        let b = w.finish();
        assert_eq!(&b[..4], &[0, 1, 0, 0]);
        assert_eq!(b[4], 7);
        assert_eq!(&b[5..12], &[0; 7]);
        assert_eq!(&b[12..20], &1.0f64.to_le_bytes());
    }

    #[test]
    fn cdr_strings_count_their_nul_and_ros1_strings_do_not() {
        let mut c = CdrWriter::little_endian();
        c.string("ab");
        assert_eq!(c.finish(), vec![0, 1, 0, 0, 3, 0, 0, 0, b'a', b'b', 0]);
        let mut r = Ros1Writer::default();
        r.string("ab");
        assert_eq!(r.finish(), vec![2, 0, 0, 0, b'a', b'b']);
    }
}
