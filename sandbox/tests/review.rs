//! Review requests on disk: filing, listing, accepting only once the registry has the variable.

mod common;
use ogr_sandbox::review::ReviewError;
use ogr_sandbox::{check, Limits, Registry, ReviewStatus, ReviewStore, ScriptSource};

const SCRIPT: &str = "// @var lateral_accel: float [m/s^2] lateral acceleration\nfn reward(obs) { #{ comfort: -abs(obs.lateral_accel), p: obs.speed } }";

#[test]
fn a_missing_variable_becomes_a_request_that_is_accepted_once_the_registry_has_it() {
    let dir = tempfile::tempdir().unwrap();
    let store = ReviewStore::new(dir.path().join("reviews"));
    let source = ScriptSource::rhai("rewards/comfort.rhai", SCRIPT);
    let registry = common::registry();
    let checked = check(&source, &registry, &Limits::default()).unwrap();
    assert_eq!(checked.missing.len(), 1);

    let proposal = ogr_sandbox::review::proposals(SCRIPT).remove(0).1;
    let (request, new) = store
        .file(
            &checked.missing[0],
            proposal,
            &source.origin,
            &source.hash(),
            "stage 2, branch 3",
        )
        .unwrap();
    assert!(new);
    assert_eq!(request.status, ReviewStatus::Pending);
    assert_eq!(request.proposed.unit.as_deref(), Some("m/s^2"));
    // Filing again for the same script is idempotent.
    let (again, new) = store
        .file(
            &checked.missing[0],
            Default::default(),
            &source.origin,
            &source.hash(),
            "x",
        )
        .unwrap();
    assert!(!new);
    assert_eq!(again.id, request.id);

    // The file is readable TOML that names everything a reviewer needs.
    let text = std::fs::read_to_string(
        dir.path()
            .join("reviews")
            .join(format!("{}.toml", request.id)),
    )
    .unwrap();
    for needle in [
        "variable = \"lateral_accel\"",
        "status = \"pending\"",
        "origin = \"stage 2, branch 3\"",
        "script_path = \"rewards/comfort.rhai\"",
    ] {
        assert!(text.contains(needle), "{needle} not in\n{text}");
    }

    // Accepting before the registry defines it fails and changes nothing.
    match store.accept(&request.id, &registry, None) {
        Err(ReviewError::NotInRegistry { variable, .. }) => assert_eq!(variable, "lateral_accel"),
        other => panic!("expected NotInRegistry, got {other:?}"),
    }
    assert_eq!(
        store.get(&request.id).unwrap().status,
        ReviewStatus::Pending
    );

    // The maintainer adds it; now accept works and names the script to recheck.
    let extended = format!("{}\n[[variable]]\nname = \"lateral_accel\"\ntype = \"float\"\nunit = \"m/s^2\"\nrange = [-10.0, 10.0]\ndescription = \"Lateral acceleration.\"\ndefault = 0.0\nsource = \"lateral_accel\"\n", common::REGISTRY);
    let registry = Registry::parse(&extended, "r.toml", &common::catalogue()).unwrap();
    let accepted = store
        .accept(&request.id, &registry, Some("exposed from the sim"))
        .unwrap();
    assert_eq!(accepted.request.status, ReviewStatus::Accepted);
    assert_eq!(accepted.recheck, ["rewards/comfort.rhai"]);
    assert!(check(&source, &registry, &Limits::default())
        .unwrap()
        .missing
        .is_empty());
    assert!(matches!(
        store.accept(&request.id, &registry, None),
        Err(ReviewError::AlreadyDecided { .. })
    ));
}

#[test]
fn reject_records_the_reason_and_list_reports_bad_files_without_losing_good_ones() {
    let dir = tempfile::tempdir().unwrap();
    let store = ReviewStore::new(dir.path());
    let read = ogr_sandbox::ObsRead {
        name: "wind".into(),
        pos: Default::default(),
    };
    let (r, _) = store
        .file(&read, Default::default(), "a.rhai", "abc", "test")
        .unwrap();
    let rejected = store.reject(&r.id, "the simulator has no wind").unwrap();
    assert_eq!(
        rejected.reviewer_comment.as_deref(),
        Some("the simulator has no wind")
    );
    std::fs::write(dir.path().join("broken.toml"), "id = 3\n").unwrap();
    let (requests, problems) = store.list().unwrap();
    assert_eq!(requests.len(), 1);
    assert_eq!(requests[0].status, ReviewStatus::Rejected);
    assert_eq!(problems.len(), 1);
    assert!(problems[0].to_string().contains("broken.toml"));
    assert!(matches!(
        store.get("../../etc/passwd"),
        Err(ReviewError::NotFound(_))
    ));
}
