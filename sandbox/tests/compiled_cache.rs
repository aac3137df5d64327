//! The cache of compiled modules: one Cranelift compile per script, then the process
//! cache, then the cache directory; a corrupted file is compiled again, not loaded.
//! (One test in its own binary: the cache and its counters are process-wide.)

mod common;
use ogr_sandbox::compiled::{cache_counts, clear_memory_cache, set_cache_dir};

#[test]
fn a_script_is_compiled_once_then_found_in_process_then_on_disk() {
    let dir = tempfile::tempdir().unwrap();
    set_cache_dir(Some(dir.path().to_path_buf()));
    let registry = common::registry();
    let frame = common::frame(&registry);
    let src = "fn reward(obs) { #{ a: exp(-obs.gap / 17.0), b: obs.lane * 3, c: clamp(obs.speed, 1.0, 2.0) } }";
    let run = || {
        let mut p = common::compile_rhai(src).unwrap();
        assert_eq!(
            p.runtime_name(),
            "rhai (compiled wasm)",
            "{:?}",
            p.not_compiled()
        );
        p.evaluate(&frame).unwrap().to_bits()
    };
    let cwasm = || {
        std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "cwasm"))
            .collect::<Vec<_>>()
    };

    let c0 = cache_counts();
    let expected = run();
    let c1 = cache_counts();
    assert_eq!(c1.compiled, c0.compiled + 1, "{c0:?} {c1:?}");
    assert_eq!(cwasm().len(), 1, "one file in the cache directory");

    assert_eq!(run(), expected);
    let c2 = cache_counts();
    assert_eq!(c2.compiled, c1.compiled, "compiled again: {c2:?}");
    assert_eq!(c2.memory_hits, c1.memory_hits + 1);

    clear_memory_cache();
    assert_eq!(run(), expected);
    let c3 = cache_counts();
    assert_eq!((c3.compiled, c3.disk_hits), (c2.compiled, c2.disk_hits + 1));

    // A flipped byte fails the trailer: compiled again, and the file rewritten.
    let file = &cwasm()[0];
    let mut bytes = std::fs::read(file).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x40;
    std::fs::write(file, &bytes).unwrap();
    clear_memory_cache();
    assert_eq!(run(), expected);
    let c4 = cache_counts();
    assert_eq!((c4.compiled, c4.disk_hits), (c3.compiled + 1, c3.disk_hits));
    clear_memory_cache();
    assert_eq!(run(), expected);
    assert_eq!(cache_counts().disk_hits, c4.disk_hits + 1);

    // Without a directory nothing is written.
    set_cache_dir(None);
    clear_memory_cache();
    std::fs::remove_file(file).unwrap();
    assert_eq!(run(), expected);
    assert!(cwasm().is_empty());
}
