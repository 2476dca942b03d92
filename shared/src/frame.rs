//! The wire structs as byte frames, for transports without shared memory
//! (the Zenoh gateway, `docs/WIRE.md` "Over Zenoh").
//!
//! A request frame is the [`RequestHeader`]'s 1968 bytes followed by the
//! cloud's N × 12 bytes; a response frame is the [`GoalResponse`]'s 4320
//! bytes. Both are exactly the shared-memory layout of `docs/WIRE.md`
//! (little-endian, no padding: the compile-time offset block in `wire.rs`
//! guarantees there is none), so a remote client needs no second schema.
//!
//! The codec writes and reads the fields in declaration order, one by one:
//! no `unsafe` transmute, and the byte order is little-endian whatever the
//! host's. It checks only the frame's shape (lengths); every field is still
//! checked by [`RequestHeader::decode`] in the daemon, as for a local client.

use core::mem::size_of;

use crate::wire::{GoalResponse, Point, RequestHeader, WireCandidate, WireError, WireTimings};
use crate::{Status, limits};

/// Bytes of a request frame's header.
pub const REQUEST_HEADER_BYTES: usize = size_of::<RequestHeader>();
/// Bytes of one point in a request frame.
pub const POINT_BYTES: usize = size_of::<Point>();
/// Bytes of a response frame.
pub const RESPONSE_BYTES: usize = size_of::<GoalResponse>();

/// A request frame: header, then the points.
pub fn encode_request(header: &RequestHeader, cloud: &[Point]) -> Vec<u8> {
    let mut w = Writer(Vec::with_capacity(
        REQUEST_HEADER_BYTES + cloud.len() * POINT_BYTES,
    ));
    let h = header;
    w.u16(h.version);
    w.u16(h.flags);
    w.u16(h.k);
    w.u16(h.steps);
    w.u16(h.instruction_len);
    w.u16(h.embedding_len);
    w.u8(h.rack_len);
    w.u8(h.mug_len);
    w.bytes(&h.reserved);
    w.u64(h.request_id);
    w.u64(h.seed);
    w.u64(h.deadline_unix_ns);
    h.listener_id.iter().for_each(|&v| w.u64(v));
    w.f32s(&h.rack_pose);
    w.f32s(&h.mug_pose);
    w.bytes(&h.rack);
    w.bytes(&h.mug);
    w.bytes(&h.instruction);
    w.f32s(&h.embedding);
    debug_assert_eq!(w.0.len(), REQUEST_HEADER_BYTES);
    cloud.iter().for_each(|p| w.f32s(p));
    w.0
}

/// The request id of a frame too short or too long to decode, so that the
/// error answer still reaches the right caller (0 when even that is cut).
pub fn request_id_of(frame: &[u8]) -> u64 {
    let at = core::mem::offset_of!(RequestHeader, request_id);
    frame
        .get(at..at + 8)
        .map_or(0, |b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
}

/// Splits a request frame into its header and cloud. Fails on a frame whose
/// length is not a header plus whole points, or that carries more points
/// than [`limits::MAX_POINTS`]; the fields themselves are not checked here.
pub fn decode_request(frame: &[u8]) -> Result<(RequestHeader, Vec<Point>), WireError> {
    if frame.len() < REQUEST_HEADER_BYTES {
        return Err(WireError {
            status: Status::BadParameter,
            message: format!(
                "request frame of {} bytes: shorter than the {REQUEST_HEADER_BYTES}-byte header",
                frame.len()
            ),
        });
    }
    let points = frame.len() - REQUEST_HEADER_BYTES;
    if !points.is_multiple_of(POINT_BYTES) {
        return Err(WireError {
            status: Status::BadParameter,
            message: format!(
                "request frame of {} bytes: after the {REQUEST_HEADER_BYTES}-byte header, {points} bytes are not whole 12-byte points",
                frame.len()
            ),
        });
    }
    let n = points / POINT_BYTES;
    if n > limits::MAX_POINTS {
        return Err(WireError {
            status: Status::TooLarge,
            message: format!("{n} points, the wire carries at most {}", limits::MAX_POINTS),
        });
    }
    let mut r = Reader(frame);
    let mut h = RequestHeader {
        version: r.u16(),
        flags: r.u16(),
        k: r.u16(),
        steps: r.u16(),
        instruction_len: r.u16(),
        embedding_len: r.u16(),
        rack_len: r.u8(),
        mug_len: r.u8(),
        reserved: r.array(),
        request_id: r.u64(),
        seed: r.u64(),
        deadline_unix_ns: r.u64(),
        ..RequestHeader::default()
    };
    h.listener_id = [r.u64(), r.u64()];
    r.f32s(&mut h.rack_pose);
    r.f32s(&mut h.mug_pose);
    h.rack = r.array();
    h.mug = r.array();
    h.instruction = r.array();
    r.f32s(&mut h.embedding);
    let cloud = (0..n)
        .map(|_| {
            let mut p = [0.0; 3];
            r.f32s(&mut p);
            p
        })
        .collect();
    debug_assert!(r.0.is_empty());
    Ok((h, cloud))
}

/// A response frame.
pub fn encode_response(response: &GoalResponse) -> Vec<u8> {
    let mut w = Writer(Vec::with_capacity(RESPONSE_BYTES));
    let r = response;
    w.u16(r.version);
    w.u16(r.status);
    w.u16(r.count);
    w.u8(r.hook);
    w.u8(r.message_len);
    w.u64(r.request_id);
    let t = &r.timings;
    for v in [
        t.queue_us,
        t.validate_us,
        t.encode_us,
        t.diffusion_us,
        t.gdc_us,
        t.total_us,
        t.batch_size,
        t.answer_flags,
    ] {
        w.u32(v);
    }
    w.bytes(&r.message);
    w.bytes(&r.hook_label);
    for c in &r.candidates {
        w.f32s(&c.goal);
        w.f32s(&c.delta);
        w.f32(c.c_gdc);
        w.u16(c.iterations);
        w.u8(c.overlap);
        w.u8(c.hook);
    }
    debug_assert_eq!(w.0.len(), RESPONSE_BYTES);
    w.0
}

/// Reads a response frame; fails unless it is exactly [`RESPONSE_BYTES`]
/// long. The version and status are the caller's to check.
pub fn decode_response(frame: &[u8]) -> Result<GoalResponse, WireError> {
    if frame.len() != RESPONSE_BYTES {
        return Err(WireError {
            status: Status::VersionMismatch,
            message: format!(
                "response frame of {} bytes, this version's is {RESPONSE_BYTES}",
                frame.len()
            ),
        });
    }
    let mut r = Reader(frame);
    let mut out = GoalResponse::new(0, Status::Ok, "");
    out.version = r.u16();
    out.status = r.u16();
    out.count = r.u16();
    out.hook = r.u8();
    out.message_len = r.u8();
    out.request_id = r.u64();
    out.timings = WireTimings {
        queue_us: r.u32(),
        validate_us: r.u32(),
        encode_us: r.u32(),
        diffusion_us: r.u32(),
        gdc_us: r.u32(),
        total_us: r.u32(),
        batch_size: r.u32(),
        answer_flags: r.u32(),
    };
    out.message = r.array();
    out.hook_label = r.array();
    for c in out.candidates.iter_mut() {
        let mut goal = [0.0; 7];
        let mut delta = [0.0; 7];
        r.f32s(&mut goal);
        r.f32s(&mut delta);
        *c = WireCandidate {
            goal,
            delta,
            c_gdc: r.f32(),
            iterations: r.u16(),
            overlap: r.u8(),
            hook: r.u8(),
        };
    }
    debug_assert!(r.0.is_empty());
    Ok(out)
}

struct Writer(Vec<u8>);

impl Writer {
    fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    fn u16(&mut self, v: u16) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn f32s(&mut self, v: &[f32]) {
        v.iter().for_each(|&x| self.f32(x));
    }
    fn bytes(&mut self, v: &[u8]) {
        self.0.extend_from_slice(v);
    }
}

/// Reads from the front; the callers checked the length first.
struct Reader<'a>(&'a [u8]);

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let (head, rest) = self.0.split_at(N);
        self.0 = rest;
        head.try_into().expect("split_at gave N bytes")
    }
    fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.take())
    }
    fn f32s(&mut self, out: &mut [f32]) {
        out.iter_mut().for_each(|x| *x = self.f32());
    }
    fn array<const N: usize>(&mut self) -> [u8; N] {
        self.take()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::flags;

    fn header() -> RequestHeader {
        let mut h = RequestHeader::default();
        h.set_rack("rack_height").unwrap();
        h.set_instruction("place the mug on the higher rack").unwrap();
        h.set_known_mug(Some("mug_train_007")).unwrap();
        h.set_mug_pose(Some([0.1, 0.2, 0.3, 0.0, 1.0, 0.0, 0.0]));
        h.flags |= flags::SKIP_GDC;
        h.k = 17;
        h.steps = 50;
        h.request_id = 0x0102_0304_0506_0708;
        h.seed = 0xdead_beef;
        h.deadline_unix_ns = 1_800_000_000_000_000_000;
        h.set_listener(0x1111_2222_3333_4444_5555_6666_7777_8888);
        h.rack_pose = [1.0, -2.0, 0.5, 0.5, 0.5, 0.5, 0.5];
        h.embedding[0] = 0.25;
        h.embedding[383] = -7.5;
        h
    }

    #[test]
    fn a_request_frame_round_trips_every_field_and_point() {
        let cloud: Vec<Point> = (0..100).map(|i| [i as f32, -(i as f32) * 0.5, 1e-3]).collect();
        let frame = encode_request(&header(), &cloud);
        assert_eq!(frame.len(), 1968 + 100 * 12);
        let (h, c) = decode_request(&frame).unwrap();
        assert_eq!(h, header());
        assert_eq!(c, cloud);
        assert_eq!(request_id_of(&frame), header().request_id);
    }

    #[test]
    fn request_fields_sit_at_the_documented_offsets() {
        // docs/WIRE.md's table: the frame is the shared-memory layout.
        let f = encode_request(&header(), &[[1.5, 2.5, 3.5]]);
        let u64_at = |o: usize| u64::from_le_bytes(f[o..o + 8].try_into().unwrap());
        let f32_at = |o: usize| f32::from_le_bytes(f[o..o + 4].try_into().unwrap());
        assert_eq!(u16::from_le_bytes([f[0], f[1]]), crate::WIRE_VERSION);
        assert_eq!(u16::from_le_bytes([f[4], f[5]]), 17, "k at 4");
        assert_eq!(f[12] as usize, "rack_height".len(), "rack_len at 12");
        assert_eq!(u64_at(16), 0x0102_0304_0506_0708, "request_id at 16");
        assert_eq!(u64_at(24), 0xdead_beef, "seed at 24");
        assert_eq!(u64_at(40), 0x5555_6666_7777_8888, "listener lo at 40");
        assert_eq!(f32_at(56), 1.0, "rack_pose at 56");
        assert_eq!(f32_at(84), 0.1, "mug_pose at 84");
        assert_eq!(&f[112..123], b"rack_height", "rack at 112");
        assert_eq!(&f[144..157], b"mug_train_007", "mug at 144");
        assert_eq!(&f[176..181], b"place", "instruction at 176");
        assert_eq!(f32_at(432), 0.25, "embedding at 432");
        assert_eq!(f32_at(432 + 383 * 4), -7.5);
        assert_eq!(f32_at(1968 + 8), 3.5, "points after the header");
    }

    #[test]
    fn a_malformed_request_frame_gets_a_status_and_says_why() {
        let frame = encode_request(&header(), &[[0.0; 3]; 4]);
        let e = decode_request(&frame[..100]).unwrap_err();
        assert_eq!(e.status, Status::BadParameter);
        assert!(e.message.contains("shorter than the 1968-byte header"), "{e}");
        assert_eq!(request_id_of(&frame[..100]), header().request_id);
        assert_eq!(request_id_of(&frame[..10]), 0);
        let e = decode_request(&frame[..frame.len() - 5]).unwrap_err();
        assert_eq!(e.status, Status::BadParameter);
        assert!(e.message.contains("not whole 12-byte points"), "{e}");
        let huge = encode_request(&header(), &vec![[0.0; 3]; limits::MAX_POINTS + 1]);
        assert_eq!(decode_request(&huge).unwrap_err().status, Status::TooLarge);
        assert!(
            decode_request(&encode_request(&header(), &[]))
                .unwrap()
                .1
                .is_empty()
        );
    }

    #[test]
    fn a_response_frame_round_trips_and_keeps_the_documented_offsets() {
        let mut r = GoalResponse::new(42, Status::HookNotOnRack, "no third hook on rack_height");
        r.set_hook_label("higher");
        r.count = 2;
        r.hook = 1;
        r.timings.gdc_us = 1234;
        r.timings.batch_size = 3;
        r.candidates[0].goal = [0.1, 0.2, 0.3, 1.0, 0.0, 0.0, 0.0];
        r.candidates[1].c_gdc = 0.75;
        r.candidates[1].iterations = 9;
        r.candidates[1].overlap = 1;
        r.candidates[63].hook = 2;
        let f = encode_response(&r);
        assert_eq!(f.len(), 4320);
        assert_eq!(decode_response(&f).unwrap(), r);
        assert_eq!(
            u64::from_le_bytes(f[8..16].try_into().unwrap()),
            42,
            "request_id at 8"
        );
        assert_eq!(&f[48..52], b"no t", "message at 48");
        assert_eq!(&f[208..214], b"higher", "hook_label at 208");
        assert_eq!(f[224 + 64 + 62], 1, "candidate 1's overlap at 224 + 64 + 62");
        let e = decode_response(&f[..4319]).unwrap_err();
        assert!(e.message.contains("4319 bytes"), "{e}");
    }
}
