//! The Unix-domain-socket + bincode 2 transport baseline of the end-to-end
//! benchmark: the same queries and the same pipeline as the daemon, with the
//! cloud serialised into a socket instead of written into shared memory.
//! Frames are a little-endian u32 length followed by bincode (standard config).

use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::Path;

use lhgd_engine::geometry::{Vec3, pose_from_array, pose_to_array};
use lhgd_engine::pipeline::{GoalQuery, Instruction, Pipeline};
use serde::{Deserialize, Serialize, de::DeserializeOwned};

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct UdsRequest {
    pub rack: String,
    pub rack_pose: [f32; 7],
    pub mug_pose: Option<[f32; 7]>,
    pub known_mug: Option<String>,
    pub instruction: String,
    pub k: u16,
    pub seed: u64,
    pub cloud: Vec<[f32; 3]>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct UdsCandidate {
    pub goal: [f32; 7],
    pub delta: [f32; 7],
    pub c_gdc: f32,
    pub iterations: u16,
    pub overlap: bool,
    pub hook: u8,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct UdsResponse {
    pub status: u16,
    pub message: String,
    pub candidates: Vec<UdsCandidate>,
}

/// Most bytes one frame may hold (a 16k-point request is ~200 kB).
const MAX_FRAME: usize = 8 << 20;

pub fn write_frame<T: Serialize>(s: &mut UnixStream, v: &T) -> std::io::Result<()> {
    let bytes = bincode::serde::encode_to_vec(v, bincode::config::standard())
        .map_err(|e| std::io::Error::other(e.to_string()))?;
    s.write_all(&(bytes.len() as u32).to_le_bytes())?;
    s.write_all(&bytes)
}

pub fn read_frame<T: DeserializeOwned>(s: &mut UnixStream, buf: &mut Vec<u8>) -> std::io::Result<T> {
    let mut len = [0u8; 4];
    s.read_exact(&mut len)?;
    let n = u32::from_le_bytes(len) as usize;
    if n > MAX_FRAME {
        return Err(std::io::Error::other(format!("frame of {n} bytes")));
    }
    buf.resize(n, 0);
    s.read_exact(buf)?;
    bincode::serde::decode_from_slice(buf, bincode::config::standard())
        .map(|(v, _)| v)
        .map_err(|e| std::io::Error::other(e.to_string()))
}

fn answer(pipeline: Option<&Pipeline>, r: UdsRequest) -> UdsResponse {
    let fail = |message: String| UdsResponse {
        status: lhgd_shared::Status::BadParameter.code(),
        message,
        candidates: vec![],
    };
    let Some(p) = pipeline else {
        // IPC-only: a fixed answer of K identity candidates, like the daemon's.
        let id = lhgd_shared::wire::IDENTITY;
        return UdsResponse {
            status: 0,
            message: String::new(),
            candidates: (0..r.k)
                .map(|_| UdsCandidate {
                    goal: id,
                    delta: id,
                    c_gdc: 0.0,
                    iterations: 0,
                    overlap: false,
                    hook: 0,
                })
                .collect(),
        };
    };
    let (Ok(rack_pose), Ok(mug_pose)) = (
        pose_from_array(r.rack_pose),
        r.mug_pose.map(pose_from_array).transpose(),
    ) else {
        return fail("bad pose".into());
    };
    let q = GoalQuery {
        rack: r.rack,
        rack_pose,
        mug_pose,
        known_mug: r.known_mug,
        instruction: Instruction::Text(r.instruction),
        cloud: r.cloud.iter().map(|&p| Vec3::from_array(p)).collect(),
        k: r.k as usize,
        seed: r.seed,
        skip_gdc: false,
        deadline: None,
    };
    match p.plan(std::slice::from_ref(&q)).pop() {
        Some(Ok(a)) => UdsResponse {
            status: 0,
            message: String::new(),
            candidates: a
                .candidates
                .iter()
                .map(|c| UdsCandidate {
                    goal: pose_to_array(&c.goal),
                    delta: pose_to_array(&c.delta),
                    c_gdc: c.c_gdc,
                    iterations: c.iterations as u16,
                    overlap: c.overlap,
                    hook: c.hook as u8,
                })
                .collect(),
        },
        Some(Err(e)) => UdsResponse {
            status: e.status().code(),
            message: e.to_string(),
            candidates: vec![],
        },
        None => fail("no answer".into()),
    }
}

/// Serves connections one after another until the process is killed.
pub fn serve(path: &Path, pipeline: Option<&Pipeline>, ready: impl FnOnce()) -> std::io::Result<()> {
    let _ = std::fs::remove_file(path);
    let listener = UnixListener::bind(path)?;
    ready();
    let mut buf = Vec::new();
    for stream in listener.incoming() {
        let mut s = stream?;
        while let Ok(req) = read_frame::<UdsRequest>(&mut s, &mut buf) {
            if write_frame(&mut s, &answer(pipeline, req)).is_err() {
                break;
            }
        }
    }
    Ok(())
}
