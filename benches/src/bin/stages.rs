//! Where a request's time goes, in process: the pipeline's own stage timings
//! (validation, encoding, diffusion, GDC) over the e2e benchmark's query
//! mixes, and how many GDC iterations the candidates needed.
//!
//! `cargo run --release -p lhgd-benches --bin stages -- [--requests 100] [--k 32]`
//!
//! Prints a markdown table: median and p90 of each stage (ms) per mix, and
//! the share of candidates that were free as predicted, freed within 16
//! iterations, freed later, or never freed (the GDC tail).

use clap::Parser;
use lhgd_benches::queries::{in_process, query};
use lhgd_engine::pipeline::{Pipeline, PipelineConfig, Timings};
use std::path::PathBuf;
use std::time::Instant;

#[global_allocator]
static ALLOCATOR: lhgd_daemon::MiMalloc = lhgd_daemon::MiMalloc;

#[derive(Parser)]
struct Args {
    /// Recorded requests per mix (after 3 unrecorded ones).
    #[arg(long, default_value_t = 100)]
    requests: usize,
    #[arg(long, default_value_t = 32)]
    k: usize,
    #[arg(long, default_value_t = 1024)]
    points: usize,
    /// Batch sizes of the throughput table (queries per `Pipeline::plan` call).
    #[arg(long, value_delimiter = ',', default_value = "1,4")]
    batches: Vec<usize>,
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    let a = Args::parse();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../assets");
    let p = Pipeline::load(
        PipelineConfig::defaults(root.clone(), root.join("weights/lhgd")),
        &burn::prelude::Device::flex(),
    )
    .expect("shipped weights load");
    println!(
        "| mix | n | validate ms | encode ms | diffusion ms | GDC ms | total ms | free | ≤ 16 it | > 16 it | stuck |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (mix, name) in [
        ("mix", "harness mix (whole cloud, mug named 3 in 4)"),
        ("view", "one view, unknown mug"),
    ] {
        let mut t: Vec<Timings> = Vec::new();
        let mut its = [0usize; 4];
        for i in 0..a.requests + 3 {
            let q = in_process(query(mix, 1000 + (i % 64) as u64, a.points, a.k));
            let r = p.plan(std::slice::from_ref(&q)).pop().expect("one answer");
            let ans = r.unwrap_or_else(|e| panic!("request {i} of `{mix}` failed: {e}"));
            if i < 3 {
                continue;
            }
            t.push(ans.timings);
            for c in &ans.candidates {
                let bucket = match (c.overlap, c.iterations) {
                    (true, _) => 3,
                    (false, 0) => 0,
                    (false, 1..=16) => 1,
                    _ => 2,
                };
                its[bucket] += 1;
            }
        }
        let stage = |f: fn(&Timings) -> u64| {
            let mut v: Vec<f64> = t.iter().map(|x| f(x) as f64 / 1e3).collect();
            format!("{:.1} / {:.1}", quantile(&mut v, 0.5), quantile(&mut v, 0.9))
        };
        let total: usize = its.iter().sum();
        let pct = |n: usize| format!("{:.1} %", 100.0 * n as f64 / total.max(1) as f64);
        println!(
            "| {name} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            t.len(),
            stage(|x| x.validate_us),
            stage(|x| x.encode_us),
            stage(|x| x.diffusion_us),
            stage(|x| x.gdc_us),
            stage(|x| x.total_us),
            pct(its[0]),
            pct(its[1]),
            pct(its[2]),
            pct(its[3]),
        );
    }
    println!(
        "\nStage cells: median / p90 over the requests. K = {}, {} points, T = 50.",
        a.k, a.points
    );
    throughput(&p, &a);
}

/// What batching buys inside the pipeline, without IPC: the same requests
/// (the harness mix) planned `b` per `plan` call, as the daemon's batches
/// are; requests per second of wall time, each batch size timed twice in
/// turn so that a slow stretch of the host shows as a spread.
fn throughput(p: &Pipeline, a: &Args) {
    let queries: Vec<_> = (0..a.requests)
        .map(|i| in_process(query("mix", 2000 + (i % 64) as u64, a.points, a.k)))
        .collect();
    let mut rates: Vec<(usize, Vec<f64>, Vec<f64>)> =
        a.batches.iter().map(|&b| (b, Vec::new(), Vec::new())).collect();
    for _round in 0..2 {
        for (b, r, busy) in &mut rates {
            let (t, cpu) = (Instant::now(), lhgd_benches::cpu_seconds("self"));
            for chunk in queries.chunks((*b).max(1)) {
                for (i, ans) in p.plan(chunk).into_iter().enumerate() {
                    ans.unwrap_or_else(|e| panic!("a request of a batch of {b} failed ({i}): {e}"));
                }
            }
            let wall = t.elapsed().as_secs_f64();
            r.push(queries.len() as f64 / wall);
            busy.push((lhgd_benches::cpu_seconds("self") - cpu) / wall);
        }
    }
    println!("\n| queries per plan call | requests | req/s (two rounds) | vs 1 per call | cores busy |");
    println!("|---:|---:|---:|---:|---:|");
    let base = rates
        .iter()
        .find(|(b, _, _)| *b == 1)
        .map(|(_, r, _)| r.iter().sum::<f64>() / r.len() as f64);
    for (b, r, busy) in &rates {
        let mean = r.iter().sum::<f64>() / r.len() as f64;
        let ratio = base.map_or("–".to_string(), |x| format!("{:.2}×", mean / x));
        let join = |v: &[f64], digits: usize| {
            v.iter()
                .map(|x| format!("{x:.digits$}"))
                .collect::<Vec<_>>()
                .join(" / ")
        };
        println!(
            "| {b} | {} | {} | {ratio} | {} |",
            queries.len(),
            join(r, 1),
            join(busy, 2)
        );
    }
    println!(
        "\nCores busy: this process's CPU time (user + system, /proc/self/stat) over the wall time; \
         {} cores here, so a batch size can gain at most cores ÷ busy over serving one at a time.",
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
}
