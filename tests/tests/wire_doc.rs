//! docs/WIRE.md is true: its status table lists every `Status` with its code,
//! name and retry rule, and its case table gives every conformance case of
//! `tests/src/clients.rs` the status the tests (and the daemon) give it.

use std::collections::BTreeMap;

use lhgd_shared::Status;
use lhgd_tests::clients::Malformation;
use lhgd_tests::wire_md_table;

#[test]
fn the_status_table_lists_every_status_with_its_code_and_retry_rule() {
    let rows = wire_md_table("## Status codes");
    let listed: BTreeMap<u16, (String, String)> = rows
        .iter()
        .map(|r| (r[0].parse().expect("a code"), (r[1].clone(), r[3].clone())))
        .collect();
    assert_eq!(listed.len(), rows.len(), "a code is listed twice");
    assert_eq!(listed.len(), Status::ALL.len(), "WIRE.md lists {listed:?}");
    for s in Status::ALL {
        let (name, retry) = listed
            .get(&s.code())
            .unwrap_or_else(|| panic!("WIRE.md does not list {s:?}"));
        assert_eq!(name, s.name(), "code {}", s.code());
        if s != Status::Ok {
            assert_eq!(
                retry.starts_with("yes"),
                s.is_transient(),
                "{s:?}: WIRE.md says retry `{retry}`"
            );
        }
    }
}

#[test]
fn every_conformance_case_is_documented_with_its_status() {
    let rows = wire_md_table("### Which request gets which status");
    let doc: BTreeMap<String, String> = rows.iter().map(|r| (r[0].clone(), r[2].clone())).collect();
    assert_eq!(
        doc.len(),
        Malformation::ALL.len(),
        "WIRE.md cases: {:?}",
        doc.keys()
    );
    for m in Malformation::ALL {
        let name = format!("{m:?}");
        let status = doc
            .get(&name)
            .unwrap_or_else(|| panic!("WIRE.md's case table lacks {name}"));
        assert_eq!(status, m.expected().name(), "case {name}");
    }
}

#[test]
fn every_status_a_request_can_cause_has_a_documented_case() {
    // Besides Ok, only load, lifecycle and bug statuses have no case: they
    // depend on the daemon's state, not on the request. Unplannable is
    // defence in depth: no request inside the workspace bound is known to
    // cause it (the isolation fuzz reaches it only by bypassing the bound).
    // DaemonUnavailable comes from the gateway's state (tests/tests/zenoh.rs).
    let caused: Vec<Status> = Malformation::ALL.iter().map(|m| m.expected()).collect();
    for s in Status::ALL {
        let state_dependent = matches!(
            s,
            Status::Ok
                | Status::Busy
                | Status::ShuttingDown
                | Status::Internal
                | Status::Unplannable
                | Status::DaemonUnavailable
        );
        assert!(
            state_dependent || caused.contains(&s),
            "{s:?} can be caused by a request but no conformance case causes it"
        );
    }
}
