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
        Err(ReviewError::UnsafeName { .. })
    ));
}

/// Every file under `dir`, recursively.
fn files_under(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let path = entry.path();
        if path.is_dir() {
            out.extend(files_under(&path));
        } else {
            out.push(path);
        }
    }
    out
}

/// `s` as a WebAssembly text string: every byte outside plain ASCII as `\hh`.
fn wat_string(s: &str) -> String {
    let body: String = s
        .bytes()
        .map(|b| match b {
            b'"' | b'\\' => format!("\\{b:02x}"),
            0x20..=0x7e => char::from(b).to_string(),
            _ => format!("\\{b:02x}"),
        })
        .collect();
    format!("\"{body}\"")
}

#[test]
fn names_from_a_module_never_reach_the_file_system_outside_the_reviews_directory() {
    let dir = tempfile::tempdir().unwrap();
    let reviews = dir.path().join("work").join("reviews");
    let store = ReviewStore::new(&reviews);
    let abs = dir.path().join("abs");
    let hostile = [
        "../escaped".to_string(),
        "../../escaped".into(),
        abs.display().to_string(),
        "/abs".into(),
        "a/b".into(),
        "a\\b".into(),
        "..".into(),
        "nul\u{0}x".into(),
        "line\nbreak".into(),
        "-flag".into(),
        "".into(),
    ];
    // The names arrive as a WebAssembly module's imports: the check lists them missing.
    let imports: String = hostile
        .iter()
        .map(|n| format!("(import \"obs\" {} (func (result f64)))", wat_string(n)))
        .collect();
    let wat = format!("(module {imports} (func (export \"reward\")))");
    let source = ScriptSource::wasm("hostile.wat", wat);
    let checked = check(&source, &common::registry(), &Limits::default()).unwrap();
    assert_eq!(
        checked.missing.len(),
        hostile.len(),
        "{:?}",
        checked.missing
    );
    for read in &checked.missing {
        let e = store
            .file(
                read,
                Default::default(),
                "hostile.wat",
                &source.hash(),
                "test",
            )
            .unwrap_err();
        assert!(
            matches!(
                e,
                ReviewError::UnsafeName {
                    what: "variable",
                    ..
                }
            ),
            "{:?}: {e}",
            read.name
        );
        assert!(
            e.to_string().contains("cannot name a review request file"),
            "{e}"
        );
    }
    assert!(
        files_under(dir.path()).is_empty(),
        "{:?}",
        files_under(dir.path())
    );
    assert!(!std::path::Path::new(&format!(
        "/{}.toml",
        ogr_sandbox::review::request_id("abs", &source.hash())
    ))
    .exists());

    // The same one check guards every read and write by id.
    let registry = common::registry();
    for id in ["../escaped-00000000", "/abs-00000000", "a/b", "x\0", ".."] {
        for e in [
            store.get(id).unwrap_err(),
            store.accept(id, &registry, None).unwrap_err(),
            store.reject(id, "no").unwrap_err(),
        ] {
            assert!(matches!(e, ReviewError::UnsafeName { .. }), "{id:?}: {e}");
        }
    }
    // A request file whose id is not its own name is not trusted to name the file
    // an accept or reject would replace.
    let read = ogr_sandbox::ObsRead {
        name: "wind".into(),
        pos: Default::default(),
    };
    let (r, _) = store
        .file(&read, Default::default(), "a.rhai", "abc", "test")
        .unwrap();
    let path = reviews.join(format!("{}.toml", r.id));
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(
        &path,
        text.replace(&format!("id = \"{}\"", r.id), "id = \"../escaped\""),
    )
    .unwrap();
    assert!(matches!(
        store.reject(&r.id, "no"),
        Err(ReviewError::Malformed { .. })
    ));
    assert_eq!(files_under(dir.path()), vec![path]);
}
