//! Issue #18 end to end over the shipped rack-general model: racks it never
//! trained on — held-out racks of the family and a user's imported mesh —
//! are served at load without retraining, hooks are chosen by what they
//! look like, "any hook" spreads its candidates over the hooks, and an
//! answer depends on its query alone.

use std::path::Path;

use burn::prelude::Device;
use lhgd_engine::geometry::{Vec3, pose, so3_exp};
use lhgd_engine::language::{RackFacts, ground};
use lhgd_engine::pipeline::{GoalQuery, Instruction, Pipeline, PipelineConfig};
use lhgd_engine::scene::import::Units;
use lhgd_engine::scene::rack_family::RackSplit;
use lhgd_engine::scene::rack_import::{RackUp, as_modeller_file, import_rack};
use lhgd_engine::scene::{AssetLibrary, Rack};
use lhgd_tests::committed_assets;
use rand::SeedableRng;

const UNSEEN: &str = "rack_unseen_000";

/// A held-out rack of the family written as a user's file (mm, y up) and
/// imported back, in `dir`: the rack JSON's path.
fn user_rack(dir: &Path) -> std::path::PathBuf {
    let lib = AssetLibrary::load(&committed_assets()).unwrap();
    let rack = lib.load_family_rack("rack_unseen_003").unwrap();
    let (mesh, mut spec) = as_modeller_file(&rack);
    spec.hooks[0].names = vec!["blue".into()];
    let obj = dir.join("workshop.obj");
    std::fs::write(&obj, mesh.to_obj("a user's rack")).unwrap();
    let imported = import_rack(
        &obj,
        &spec,
        &dir.join("workshop.hooks.json"),
        "workshop",
        Units::Auto,
        RackUp::Y,
    )
    .unwrap();
    imported.rack.write(dir).unwrap();
    dir.join("workshop.json")
}

fn pipeline(rack_files: Vec<std::path::PathBuf>) -> Pipeline {
    let cfg = PipelineConfig {
        racks: vec![UNSEEN.into(), "rack_height".into()],
        rack_files,
        steps: Some(10),
        ..PipelineConfig::defaults(committed_assets(), committed_assets().join("weights/lhgd_racks"))
    };
    Pipeline::load(cfg, &Device::flex()).expect("the rack-general model serves held-out and user racks")
}

fn query(p: &Pipeline, rack: &str, instruction: &str, seed: u64) -> GoalQuery {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mug = p.assets.mug("mug_unseen_002").unwrap();
    let mug_pose = pose(so3_exp(Vec3::new(0.3, -0.2, 1.0)), Vec3::new(0.3, -0.3, 0.1));
    let cloud = mug
        .sample_cloud(1024, &mut rng)
        .iter()
        .map(|&q| mug_pose.transform_point(q))
        .collect();
    GoalQuery {
        rack: rack.into(),
        rack_pose: pose(so3_exp(Vec3::new(0.0, 0.0, 0.4)), Vec3::new(0.6, 0.0, 0.0)),
        mug_pose: Some(mug_pose),
        known_mug: Some("mug_unseen_002".into()),
        instruction: Instruction::Text(instruction.into()),
        cloud,
        k: 6,
        seed,
        skip_gdc: true,
        deadline: None,
    }
}

#[test]
fn racks_never_trained_on_are_served_and_their_hooks_named_by_attribute() {
    let dir = tempfile::tempdir().unwrap();
    let p = pipeline(vec![user_rack(dir.path())]);
    assert_eq!(p.racks(), [UNSEEN, "rack_height", "workshop"]);
    for rack in [UNSEEN, "rack_height", "workshop"] {
        let served: &Rack = p.served_rack(rack).unwrap();
        let facts = RackFacts::of(served);
        let valid = p.valid_instructions(rack).unwrap();
        assert!(valid.len() >= 2, "{rack}: {valid:?}");
        for s in &valid {
            let want = ground(s, &facts).unwrap().hook;
            let a = p
                .plan(&[query(&p, rack, s, 7)])
                .remove(0)
                .unwrap_or_else(|e| panic!("{rack} / {s}: {e}"));
            assert_eq!(a.candidates.len(), 6, "{rack} / {s}");
            assert_eq!(
                a.hook,
                want.map(|h| served.hooks[h].label.clone()),
                "{rack} / {s}"
            );
            assert!(a.candidates.iter().all(|c| c.goal.translation.is_finite()));
        }
    }
    // The owner's name grounds; an attribute the rack lacks is refused with its phrasings.
    let a = p
        .plan(&[query(&p, "workshop", "place the mug on the blue hook", 1)])
        .remove(0)
        .unwrap();
    assert_eq!(a.hook.as_deref(), Some("hook_0"));
    let err = p
        .plan(&[query(&p, "rack_height", "the tilted hook", 1)])
        .remove(0)
        .unwrap_err();
    assert!(
        err.to_string().contains("place the mug on the higher rack"),
        "{err}"
    );
}

#[test]
fn any_hook_spreads_the_candidates_and_answers_depend_on_the_query_alone() {
    let p = pipeline(vec![]);
    let rack = p.served_rack(UNSEEN).unwrap();
    assert!(rack.hooks.len() >= 2, "{UNSEEN} has {} hooks", rack.hooks.len());
    let any = query(&p, UNSEEN, "place the mug on any hook", 3);
    let alone = p.plan(std::slice::from_ref(&any)).remove(0).unwrap();
    // Raw samples (no GDC) in the hook frames land near their own hooks:
    // the candidates go to more than one hook.
    let used: std::collections::HashSet<usize> = alone.candidates.iter().map(|c| c.hook).collect();
    assert!(used.len() >= 2, "any hook used only {used:?}");
    // Batched with other queries (one of them split over hooks too), bit for bit.
    let mates = [
        query(&p, "rack_height", "the right hook", 11),
        any.clone(),
        query(&p, UNSEEN, "any hook", 12),
    ];
    let batched = p.plan(&mates).remove(1).unwrap();
    for (a, b) in alone.candidates.iter().zip(&batched.candidates) {
        assert_eq!(
            a.goal.translation.to_array().map(f32::to_bits),
            b.goal.translation.to_array().map(f32::to_bits)
        );
        assert_eq!(
            a.goal.rotation.to_array().map(f32::to_bits),
            b.goal.rotation.to_array().map(f32::to_bits)
        );
    }
    // And with GDC on.
    let full = GoalQuery {
        skip_gdc: false,
        ..any
    };
    let a = p.plan(std::slice::from_ref(&full)).remove(0).unwrap();
    let b = p
        .plan(&[query(&p, UNSEEN, "the first hook", 5), full])
        .remove(1)
        .unwrap();
    assert_eq!(a.candidates, b.candidates);
}

#[test]
fn the_paper_model_refuses_a_rack_it_has_no_labels_for() {
    let cfg = PipelineConfig {
        racks: vec![UNSEEN.into()],
        ..PipelineConfig::defaults(committed_assets(), committed_assets().join("weights/lhgd"))
    };
    let err = Pipeline::load(cfg, &Device::flex())
        .err()
        .expect("refused")
        .to_string();
    assert!(
        err.contains(UNSEEN) && err.contains("rack-general model"),
        "{err}"
    );
}

#[test]
fn the_shipped_rack_general_model_never_saw_a_held_out_or_paper_rack() {
    let lib = AssetLibrary::load(&committed_assets()).unwrap();
    let cfg: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(committed_assets().join("weights/lhgd_racks/config.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(cfg["conditioning"], "hook");
    let trained = cfg["notes"]["train_rack_digests"].as_object().unwrap();
    assert!(trained.len() >= 100, "{} racks", trained.len());
    let held_out = lib
        .load_family(&[RackSplit::Unseen, RackSplit::OutOfFamily])
        .unwrap();
    for r in held_out.iter().chain(&lib.racks) {
        assert!(!trained.contains_key(&r.meta.id), "trained on {}", r.meta.id);
    }
    let train = lib.load_family(&[RackSplit::Train]).unwrap();
    assert!(trained.keys().all(|id| train.iter().any(|r| &r.meta.id == id)));
}

/// Through the daemon process: a rack its config names by path (a user's
/// import, not in the asset library) is served, and each answer names the
/// hook the instruction chose — index and label — with every candidate on
/// it. The daemon once built its answers' hook table from the asset library
/// alone, so a user's rack answered "any hook" to "the blue hook".
#[test]
fn the_daemon_serves_a_user_rack_by_path_and_its_answers_name_the_chosen_hook() {
    use lhgd_client::{Client, ClientConfig};
    use lhgd_tests::clients::mug_query;
    use lhgd_tests::harness::{DaemonProcess, small_config, unique_service};

    let dir = tempfile::tempdir().unwrap();
    let rack_json = user_rack(dir.path());
    let service = unique_service("user-rack");
    let racks = format!("racks = [\"rack_height\", {:?}]", rack_json.display().to_string());
    let config = small_config(
        dir.path(),
        &service,
        &[
            ("weights/lhgd\"", "weights/lhgd_racks\""),
            ("racks = [\"rack_height\"]", &racks),
        ],
    );
    let daemon = DaemonProcess::start(
        Path::new(env!("CARGO_BIN_EXE_lhgd-test-daemon")),
        &config,
        &service,
        &[],
        std::time::Duration::from_secs(60),
    );
    let client = Client::connect(&ClientConfig {
        service: service.clone(),
        timeout: std::time::Duration::from_secs(60),
        ..ClientConfig::default()
    })
    .unwrap();
    let rack = Rack::load(&rack_json).unwrap();
    let facts = RackFacts::of(&rack);
    for instruction in ["place the mug on the blue hook", "place the mug on the last hook"] {
        let want = ground(instruction, &facts).unwrap().hook.unwrap();
        let q = lhgd_client::GoalQuery {
            rack: "workshop".into(),
            instruction: lhgd_client::Instruction::Text(instruction.into()),
            ..mug_query(2, 512, 4)
        };
        let a = client
            .plan(&q)
            .unwrap_or_else(|e| panic!("{instruction}: {e}\n{}", daemon.log_text()));
        assert_eq!(
            a.hook,
            Some((want as u8, rack.hooks[want].label.clone())),
            "{instruction}"
        );
        assert!(
            a.candidates.iter().all(|c| c.hook as usize == want),
            "{instruction}: {:?}",
            a.candidates
        );
    }
    // Both phrasings must not pick the same hook, or the test tells nothing.
    assert_ne!(
        ground("the blue hook", &facts).unwrap().hook,
        ground("the last hook", &facts).unwrap().hook
    );
}
