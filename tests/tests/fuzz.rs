//! Fuzzing the daemon's request boundary without nightly: proptest feeds
//! arbitrary header *bytes* (every bit pattern is a valid `RequestHeader`:
//! it holds only integers, floats and byte arrays) and arbitrary clouds
//! through `RequestHeader::decode` and, for those that pass, the daemon's
//! conversion and the engine pipeline. Nothing may panic; every rejection
//! carries a status and a message.

use std::sync::OnceLock;

use burn::prelude::Device;
use lhgd_engine::pipeline::{Pipeline, PipelineConfig};
use lhgd_shared::wire::{Point, RequestHeader};
use lhgd_shared::{Status, limits};
use lhgd_tests::committed_assets;
use proptest::prelude::*;

/// Reads a header from its documented byte layout (docs/WIRE.md), the way
/// a foreign client's bytes arrive; offsets are those the compile-time
/// assertions in `shared/src/wire.rs` pin.
fn header_from_bytes(b: &[u8]) -> RequestHeader {
    assert_eq!(b.len(), std::mem::size_of::<RequestHeader>());
    let u16_at = |o: usize| u16::from_le_bytes([b[o], b[o + 1]]);
    let u64_at = |o: usize| u64::from_le_bytes(b[o..o + 8].try_into().unwrap());
    let f32_at = |o: usize| f32::from_le_bytes(b[o..o + 4].try_into().unwrap());
    let pose_at = |o: usize| std::array::from_fn(|i| f32_at(o + 4 * i));
    RequestHeader {
        version: u16_at(0),
        flags: u16_at(2),
        k: u16_at(4),
        steps: u16_at(6),
        instruction_len: u16_at(8),
        embedding_len: u16_at(10),
        rack_len: b[12],
        mug_len: b[13],
        reserved: [b[14], b[15]],
        request_id: u64_at(16),
        seed: u64_at(24),
        deadline_unix_ns: u64_at(32),
        listener_id: [u64_at(40), u64_at(48)],
        rack_pose: pose_at(56),
        mug_pose: pose_at(84),
        rack: b[112..144].try_into().unwrap(),
        mug: b[144..176].try_into().unwrap(),
        instruction: b[176..432].try_into().unwrap(),
        embedding: std::array::from_fn(|i| f32_at(432 + 4 * i)),
    }
}

fn pipeline() -> &'static Pipeline {
    static P: OnceLock<Pipeline> = OnceLock::new();
    P.get_or_init(|| {
        let mut cfg = PipelineConfig::defaults(committed_assets(), committed_assets().join("weights/lhgd"));
        cfg.racks = vec!["rack_height".into()];
        cfg.steps = Some(2);
        cfg.gdc.max_iters = 2;
        cfg.max_k = 2;
        cfg.max_points = 2048;
        Pipeline::load(cfg, &Device::flex()).unwrap()
    })
}

/// A mostly-valid header with some fields replaced by fuzz bytes, so the
/// fuzzer reaches deep into decoding instead of failing on `version` alone.
fn nudged(raw: &[u8], mask: u32) -> RequestHeader {
    let mut good = RequestHeader::default();
    good.set_rack("rack_height").unwrap();
    good.set_instruction("place the mug on the higher rack").unwrap();
    good.k = 1;
    let fuzz = header_from_bytes(raw);
    let take = |bit: u32| mask & (1 << bit) != 0;
    if take(0) {
        good.flags = fuzz.flags;
    }
    if take(1) {
        good.k = fuzz.k;
    }
    if take(2) {
        good.steps = fuzz.steps;
    }
    if take(3) {
        good.instruction_len = fuzz.instruction_len;
        good.instruction = fuzz.instruction;
    }
    if take(4) {
        good.rack_len = fuzz.rack_len;
        good.rack = fuzz.rack;
    }
    if take(5) {
        good.mug_len = fuzz.mug_len;
        good.mug = fuzz.mug;
    }
    if take(6) {
        good.rack_pose = fuzz.rack_pose;
    }
    if take(7) {
        good.mug_pose = fuzz.mug_pose;
    }
    if take(8) {
        good.embedding_len = fuzz.embedding_len;
        good.embedding = fuzz.embedding;
    }
    if take(9) {
        good.version = fuzz.version;
    }
    good
}

fn cloud_strategy() -> impl Strategy<Value = Vec<Point>> {
    let coord = prop_oneof![
        8 => -0.5f32..0.5,
        1 => any::<f32>(),
        1 => Just(f32::NAN),
    ];
    prop::collection::vec([coord.clone(), coord.clone(), coord], 0..400)
}

fn check(h: &RequestHeader, cloud: &[Point], plan: bool) {
    match h.decode(cloud, 2048) {
        Err(e) => {
            assert_ne!(e.status, Status::Ok);
            assert!(!e.message.is_empty());
        }
        Ok(d) => {
            let defaults = lhgd_daemon::convert::Defaults { k: 1, steps: 2 };
            match lhgd_daemon::convert::to_query(&d, defaults, std::time::Instant::now(), 0) {
                Err(e) => assert_ne!(e.status, Status::Ok),
                Ok(q) if plan => {
                    for r in pipeline().plan(std::slice::from_ref(&q)) {
                        match r {
                            Ok(a) => assert!(a.candidates.len() <= limits::MAX_K),
                            Err(e) => assert!(!e.to_string().is_empty()),
                        }
                    }
                }
                Ok(_) => {}
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 10_000, failure_persistence: None, ..ProptestConfig::default() })]

    /// 10⁴ cases of arbitrary header bytes and clouds through decoding and conversion.
    #[test]
    fn arbitrary_bytes_never_panic_the_boundary(
        raw in prop::collection::vec(any::<u8>(), 1968),
        mask in any::<u32>(),
        cloud in cloud_strategy(),
    ) {
        check(&header_from_bytes(&raw), &cloud, false);
        check(&nudged(&raw, mask), &cloud, false);
    }
}

fn unit_pose() -> impl Strategy<Value = [f32; 7]> {
    (
        [-1.0f32..1.0, -1.0f32..1.0, -0.5f32..0.5],
        [-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0],
    )
        .prop_filter_map("a quaternion needs a length", |(t, q)| {
            let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
            (n > 0.1).then(|| [t[0], t[1], t[2], q[0] / n, q[1] / n, q[2] / n, q[3] / n])
        })
}

/// Headers that pass the wire checks but vary everything the pipeline
/// looks at: instruction (valid, ungrounded, wrong hook, arbitrary text),
/// rack and mug ids, poses, flags, K.
fn pipeline_header() -> impl Strategy<Value = RequestHeader> {
    let instruction = prop_oneof![
        Just("place the mug on the higher rack".to_string()),
        Just("Place the mug on the LOWER rack.".to_string()),
        Just("place the mug on the arbitrary rack".to_string()),
        Just("place the mug on the red rack".to_string()),
        Just("place the mug on the longer rack".to_string()),
        "\\PC{0,60}",
    ];
    let rack = prop_oneof![4 => Just("rack_height".to_string()), 1 => "[a-z_]{1,32}"];
    let mug = prop_oneof![
        Just(None),
        Just(Some("mug_train_000".to_string())),
        Just(Some("mug_nope".to_string()))
    ];
    (
        instruction,
        rack,
        mug,
        unit_pose(),
        prop::option::of(unit_pose()),
        1u16..=2,
        any::<bool>(),
        any::<u64>(),
    )
        .prop_map(|(text, rack, mug, rack_pose, mug_pose, k, skip, seed)| {
            let mut h = RequestHeader::default();
            h.set_rack(&rack).unwrap();
            let _ = h.set_instruction(&text);
            h.set_known_mug(mug.as_deref()).unwrap();
            h.rack_pose = rack_pose;
            h.set_mug_pose(mug_pose);
            h.k = k;
            h.seed = seed;
            if skip {
                h.flags |= lhgd_shared::wire::flags::SKIP_GDC;
            }
            h
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, failure_persistence: None, ..ProptestConfig::default() })]

    /// What passes the wire checks reaches the pipeline, which must answer or refuse.
    #[test]
    fn decoded_requests_never_panic_the_pipeline(
        h in pipeline_header(),
        cloud in prop::collection::vec([-0.1f32..0.1, -0.1f32..0.1, 0.0f32..0.15], 64..300),
    ) {
        check(&h, &cloud, true);
    }
}

#[test]
fn the_byte_reader_agrees_with_the_struct_layout() {
    // A header written field by field reads back identically from its bytes,
    // checking docs/WIRE.md's offsets from the other side.
    let mut h = RequestHeader::default();
    h.set_rack("rack_height").unwrap();
    h.set_instruction("place the mug on the lower rack").unwrap();
    h.seed = 0x0102_0304_0506_0708;
    h.rack_pose = [0.1, 0.2, 0.3, 1.0, 0.0, 0.0, 0.0];
    h.embedding[383] = 7.5;
    let mut bytes = Vec::with_capacity(1968);
    bytes.extend_from_slice(&h.version.to_le_bytes());
    bytes.extend_from_slice(&h.flags.to_le_bytes());
    bytes.extend_from_slice(&h.k.to_le_bytes());
    bytes.extend_from_slice(&h.steps.to_le_bytes());
    bytes.extend_from_slice(&h.instruction_len.to_le_bytes());
    bytes.extend_from_slice(&h.embedding_len.to_le_bytes());
    bytes.extend_from_slice(&[h.rack_len, h.mug_len, 0, 0]);
    for v in [
        h.request_id,
        h.seed,
        h.deadline_unix_ns,
        h.listener_id[0],
        h.listener_id[1],
    ] {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    for v in h.rack_pose.iter().chain(&h.mug_pose) {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    bytes.extend_from_slice(&h.rack);
    bytes.extend_from_slice(&h.mug);
    bytes.extend_from_slice(&h.instruction);
    for v in &h.embedding {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    assert_eq!(header_from_bytes(&bytes), h);
}
