//! The Ray executor against a real Ray: a head started on loopback (two CPUs), the
//! tiny preset trained and a two-run experiment run with `--executor ray` and with the
//! local executor, and the runs' tables compared byte for byte. Ray comes from `scripts/ray-venv.sh` (a virtual
//! environment cached under target/); without Python the test says so loudly and
//! skips, unless `OGR_REQUIRE_RAY` is set (scripts/test.sh sets it), when it fails. The head is stopped whatever happens (the guard's `Drop`).

#[path = "common/runs.rs"]
mod runs;
#[path = "common/venv.rs"]
mod venv;

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The `ray` command of the cached environment, or None (said loudly) without Python.
fn ray_command() -> Option<PathBuf> {
    venv::installed("scripts/ray-venv.sh", "OGR_REQUIRE_RAY", "Ray")
}

/// `n` distinct ports nothing listens on now (from the kernel's ephemeral range, all
/// bound at once so none comes twice).
fn free_ports(n: usize) -> Vec<u16> {
    let held: Vec<TcpListener> = (0..n)
        .map(|_| TcpListener::bind("127.0.0.1:0").unwrap())
        .collect();
    held.iter()
        .map(|l| l.local_addr().unwrap().port())
        .collect()
}

/// The first of 101 consecutive free ports for Ray's workers, below the ephemeral
/// range (32768 and up on Linux) that [`free_ports`] draws from, so the two never
/// overlap (Ray refuses to start when they do).
fn worker_ports() -> u16 {
    (10_000..32_000u16)
        .step_by(101)
        .find(|&base| (base..=base + 100).all(|p| TcpListener::bind(("127.0.0.1", p)).is_ok()))
        .expect("no free range of 101 ports below 32000")
}

/// A Ray head started by this test; dropping it stops it and everything it started
/// (its process group), whatever state the test is in.
struct Head {
    child: Child,
    dashboard: u16,
    temp: PathBuf,
    log: PathBuf,
}

impl Head {
    /// Starts a head, its output in `log`.
    fn start(ray: &Path, log: &Path) -> Head {
        let ports = free_ports(9);
        let dashboard = ports[0];
        let temp = PathBuf::from(format!("/tmp/ogr-ray-{}", std::process::id()));
        let worker = worker_ports();
        let out = std::fs::File::create(log).unwrap();
        let mut cmd = Command::new(ray);
        cmd.args(["start", "--head", "--block", "--disable-usage-stats"])
            .args(["--num-cpus", "2", "--num-gpus", "0"])
            .args([
                "--node-ip-address",
                "127.0.0.1",
                "--dashboard-host",
                "127.0.0.1",
            ])
            .args(["--object-store-memory", "100000000"])
            .arg(format!("--port={}", ports[1]))
            .arg(format!("--dashboard-port={dashboard}"))
            .arg(format!("--ray-client-server-port={}", ports[2]))
            .arg(format!("--node-manager-port={}", ports[3]))
            .arg(format!("--object-manager-port={}", ports[4]))
            .arg(format!("--dashboard-agent-listen-port={}", ports[5]))
            .arg(format!("--dashboard-agent-grpc-port={}", ports[6]))
            .arg(format!("--metrics-export-port={}", ports[7]))
            .arg(format!("--runtime-env-agent-port={}", ports[8]))
            .arg(format!("--min-worker-port={worker}"))
            .arg(format!("--max-worker-port={}", worker + 100))
            .arg(format!("--temp-dir={}", temp.display()))
            .stdout(out.try_clone().unwrap())
            .stderr(out)
            .process_group(0);
        let child = cmd.spawn().unwrap();
        Head {
            child,
            dashboard,
            temp,
            log: log.to_path_buf(),
        }
    }

    /// The branch jobs the head ran to success (`GET /api/jobs/`).
    fn succeeded_branch_jobs(&self) -> usize {
        let reply = http_get(self.dashboard, "/api/jobs/").expect("the dashboard answers");
        let body = &reply[reply.find("\r\n\r\n").expect("a body") + 4..];
        let jobs: Vec<serde_json::Value> = serde_json::from_str(body).expect(body);
        jobs.iter()
            .filter(|j| j["status"] == "SUCCEEDED")
            .filter(|j| {
                j["entrypoint"]
                    .as_str()
                    .is_some_and(|e| e.contains("'branch' 'run'"))
            })
            .count()
    }

    fn address(&self) -> String {
        format!("http://127.0.0.1:{}", self.dashboard)
    }

    /// Waits until the Job Submission API answers.
    fn wait_ready(&mut self) {
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(120) {
            if let Some(status) = self.child.try_wait().unwrap() {
                let log = std::fs::read_to_string(&self.log).unwrap_or_default();
                panic!("ray start exited early ({status}):\n{log}");
            }
            if http_get(self.dashboard, "/api/jobs/").is_some_and(|r| r.starts_with("HTTP/1.1 200"))
            {
                return;
            }
            std::thread::sleep(Duration::from_millis(500));
        }
        panic!("the Ray dashboard did not answer within 120 s");
    }
}

impl Drop for Head {
    fn drop(&mut self) {
        let pgid = self.child.id() as i32;
        // SAFETY: kill(2) with a negative pid signals the process group this test
        // created for the head (`process_group(0)` made the child its leader); no
        // memory is shared with the call.
        unsafe {
            libc::kill(-pgid, libc::SIGTERM);
        }
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(15) {
            if self.child.try_wait().ok().flatten().is_some() {
                break;
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        // SAFETY: as above; whatever of the group survived SIGTERM is killed.
        unsafe {
            libc::kill(-pgid, libc::SIGKILL);
        }
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.temp);
    }
}

/// A GET on loopback (the reply's text), None when nothing answers.
fn http_get(port: u16, path: &str) -> Option<String> {
    let mut s = TcpStream::connect(("127.0.0.1", port)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n"
    )
    .ok()?;
    let mut reply = String::new();
    s.read_to_string(&mut reply).ok()?;
    Some(reply)
}

/// `ogr ARGS` in `cwd` (which it creates); its wall time and stdout.
fn ogr(cwd: &Path, args: &[&str]) -> (f64, String) {
    std::fs::create_dir_all(cwd).unwrap();
    let t0 = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_ogr"))
        .arg("--registry")
        .arg(root().join("observation_registry.toml"))
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    (t0.elapsed().as_secs_f64(), stdout)
}

/// The final evaluation tables of `ogr train`'s output (what follows "final policy").
fn final_tables(stdout: &str) -> &str {
    let start = stdout.find("final policy").expect("no final table");
    let end = stdout[start..]
        .find("time ")
        .map_or(stdout.len(), |e| start + e);
    &stdout[start..end]
}

/// `ogr train --preset tiny` in `cwd` with `extra` flags.
fn train(cwd: &Path, extra: &[&str]) -> (f64, String) {
    let mut args = vec!["train", "--preset", "tiny", "--seed", "11", "--out", "r"];
    args.extend(extra);
    ogr(cwd, &args)
}

/// `ogr experiment evolution` over two seeds of the tiny preset (two runs) in `cwd`.
fn experiment(cwd: &Path, extra: &[&str]) {
    let mut args = vec![
        "experiment",
        "evolution",
        "--preset",
        "tiny",
        "--seeds",
        "2",
        "--eval-episodes",
        "1",
        "--out",
        "res",
    ];
    args.extend(extra);
    ogr(cwd, &args);
}

/// An experiment's table (its markdown from the first table row: the command differs).
fn experiment_table(dir: &Path) -> String {
    let md = std::fs::read_to_string(dir.join("res/evolution.md")).unwrap();
    md[md.find("| OGR after").expect("no table")..].to_string()
}

#[test]
fn the_tiny_preset_and_an_experiment_on_a_ray_head_give_the_local_runs_byte_for_byte() {
    let Some(ray) = ray_command() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let mut head = Head::start(&ray, &tmp.path().join("ray-head.log"));
    head.wait_ready();
    let ray_flags = ["--executor", "ray", "--ray-address", &head.address()];
    let (ray_s, ray_out) = train(&tmp.path().join("ray"), &ray_flags);
    experiment(&tmp.path().join("ray"), &ray_flags);
    // 2 stages × 2 branches of the run, and of each of the experiment's two runs.
    assert_eq!(head.succeeded_branch_jobs(), 4 + 2 * 4);
    drop(head);
    let (local_s, local_out) = train(&tmp.path().join("local"), &[]);
    experiment(&tmp.path().join("local"), &[]);
    for seed in [7, 8] {
        let memory = |d: &str| {
            tmp.path()
                .join(d)
                .join(format!("res/table1/ogr-s{seed}/memory.sqlite"))
        };
        runs::assert_same(&memory("local"), &memory("ray"));
    }
    assert_eq!(
        experiment_table(&tmp.path().join("local")),
        experiment_table(&tmp.path().join("ray"))
    );
    let memory = |d: &str| tmp.path().join(d).join("r/memory.sqlite");
    runs::assert_same(&memory("local"), &memory("ray"));
    assert_eq!(final_tables(&local_out), final_tables(&ray_out));
    let config = std::fs::read_to_string(tmp.path().join("ray/r/config.toml")).unwrap();
    assert!(config.contains("executor = \"ray\""), "{config}");
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    eprintln!(
        "tiny preset: local {local_s:.1} s, ray {ray_s:.1} s (ratio {:.2}); load {}",
        ray_s / local_s,
        load.trim()
    );
}
