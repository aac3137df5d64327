//! The engine for compiled rewards and the cache of their native code.

use sha2::{Digest, Sha256};
use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, OnceLock};
use wasmtime::{Config, Engine, Module};

/// The environment variable naming an on-disk cache directory (when
/// [`set_cache_dir`] was not called).
pub const CACHE_DIR_ENV: &str = "OGR_COMPILED_CACHE";

/// Modules kept in process; the oldest is dropped beyond this.
const MEMORY_ENTRIES: usize = 512;

/// How often the cache answered since the process started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CacheCounts {
    /// Modules compiled by Cranelift.
    pub compiled: u64,
    /// Modules found in process.
    pub memory_hits: u64,
    /// Modules loaded from the cache directory.
    pub disk_hits: u64,
}

static COMPILED: AtomicU64 = AtomicU64::new(0);
static MEMORY_HITS: AtomicU64 = AtomicU64::new(0);
static DISK_HITS: AtomicU64 = AtomicU64::new(0);

/// The cache's counters so far (for reports and tests).
pub fn cache_counts() -> CacheCounts {
    CacheCounts {
        compiled: COMPILED.load(Ordering::Relaxed),
        memory_hits: MEMORY_HITS.load(Ordering::Relaxed),
        disk_hits: DISK_HITS.load(Ordering::Relaxed),
    }
}

/// `None` until first use; then the directory in use, if any.
static DIR: OnceLock<Mutex<Option<PathBuf>>> = OnceLock::new();

fn dir_cell() -> &'static Mutex<Option<PathBuf>> {
    DIR.get_or_init(|| Mutex::new(std::env::var_os(CACHE_DIR_ENV).map(PathBuf::from)))
}

/// Sets (or, with `None`, turns off) the on-disk cache of compiled modules. The
/// directory is created when first written. Its files are native code: only point
/// this at a directory as trusted as the binary. Without a call, the directory is
/// [`CACHE_DIR_ENV`] if set, else there is no disk cache.
pub fn set_cache_dir(dir: Option<PathBuf>) {
    if let Ok(mut d) = dir_cell().lock() {
        *d = dir;
    }
}

fn cache_dir() -> Option<PathBuf> {
    dir_cell().lock().ok().and_then(|d| d.clone())
}

/// Drops every module kept in process (programs already compiled keep theirs); the
/// next compile of each script loads it from the cache directory or compiles it again.
pub fn clear_memory_cache() {
    if let Ok(mut m) = memory().lock() {
        m.modules.clear();
        m.order.clear();
    }
}

/// The fuel-free engine for compiled rewards, one per native-stack limit.
pub(crate) fn engine(stack_bytes: usize) -> Result<Engine, String> {
    static ENGINES: OnceLock<Mutex<HashMap<usize, Engine>>> = OnceLock::new();
    let mut engines = ENGINES
        .get_or_init(Default::default)
        .lock()
        .map_err(|_| "the engine cache is poisoned".to_string())?;
    if let Some(e) = engines.get(&stack_bytes) {
        return Ok(e.clone());
    }
    let mut config = Config::new();
    // No fuel: compiled code has no loops, no recursion, no memory growth (see the
    // module documentation), so it is bounded by its size.
    config
        .consume_fuel(false)
        .max_wasm_stack(stack_bytes)
        .cranelift_opt_level(wasmtime::OptLevel::Speed);
    let engine = Engine::new(&config).map_err(|e| format!("cannot configure wasmtime: {e}"))?;
    engines.insert(stack_bytes, engine.clone());
    Ok(engine)
}

struct Memory {
    modules: HashMap<String, Module>,
    order: VecDeque<String>,
}

fn memory() -> &'static Mutex<Memory> {
    static MEMORY: OnceLock<Mutex<Memory>> = OnceLock::new();
    MEMORY.get_or_init(|| {
        Mutex::new(Memory {
            modules: HashMap::new(),
            order: VecDeque::new(),
        })
    })
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The native module for the WebAssembly `bytes`: from the process cache, the disk
/// cache, or compiled now (and stored in both).
pub(crate) fn module(engine: &Engine, stack_bytes: usize, bytes: &[u8]) -> Result<Module, String> {
    let key = format!("{}-{stack_bytes}", hex(&Sha256::digest(bytes)));
    if let Some(m) = memory()
        .lock()
        .ok()
        .and_then(|m| m.modules.get(&key).cloned())
    {
        MEMORY_HITS.fetch_add(1, Ordering::Relaxed);
        return Ok(m);
    }
    let dir = cache_dir();
    let from_disk = dir.as_deref().and_then(|d| load(engine, &d.join(&key)));
    let module = match from_disk {
        Some(m) => {
            DISK_HITS.fetch_add(1, Ordering::Relaxed);
            m
        }
        None => {
            let m = Module::from_binary(engine, bytes)
                .map_err(|e| format!("wasmtime refused the generated module: {e}"))?;
            COMPILED.fetch_add(1, Ordering::Relaxed);
            if let Some(d) = &dir {
                // A cache that cannot be written is only slower.
                let _ = store(&m, d, &key);
            }
            m
        }
    };
    if let Ok(mut mem) = memory().lock() {
        if mem.order.len() >= MEMORY_ENTRIES {
            if let Some(old) = mem.order.pop_front() {
                mem.modules.remove(&old);
            }
        }
        mem.order.push_back(key.clone());
        mem.modules.insert(key, module.clone());
    }
    Ok(module)
}

const EXT: &str = "cwasm";

/// A serialised module, if the file exists, its trailer matches and wasmtime accepts it.
fn load(engine: &Engine, stem: &Path) -> Option<Module> {
    let data = std::fs::read(stem.with_extension(EXT)).ok()?;
    let (body, trailer) = data.split_at_checked(data.len().checked_sub(32)?)?;
    if Sha256::digest(body).as_slice() != trailer {
        return None;
    }
    // SAFETY: `Module::deserialize` runs the bytes as native code. They are the output
    // of `Module::serialize` written by `store` into the cache directory, which the
    // documentation requires to be trusted; the SHA-256 trailer rules out torn or
    // corrupted files, and wasmtime itself refuses output of another version or
    // configuration (then the module is compiled again).
    #[allow(unsafe_code)]
    unsafe {
        Module::deserialize(engine, body).ok()
    }
}

/// Writes the serialised module and its SHA-256 trailer, atomically (temp + rename).
fn store(module: &Module, dir: &Path, key: &str) -> Result<(), String> {
    let mut data = module.serialize().map_err(|e| e.to_string())?;
    let digest = Sha256::digest(&data);
    data.extend_from_slice(&digest);
    std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
    let tmp = dir.join(format!("{key}.{}.tmp", std::process::id()));
    std::fs::write(&tmp, &data).map_err(|e| e.to_string())?;
    std::fs::rename(&tmp, dir.join(format!("{key}.{EXT}"))).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        e.to_string()
    })
}
