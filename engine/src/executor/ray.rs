//! The Ray executor: each job is a Ray job, `ogr branch run DIR`, submitted through
//! the cluster's Job Submission REST API (`POST /api/jobs/` with the entrypoint and the
//! CPUs and GPUs it reserves), polled (`GET /api/jobs/{id}`) until it ends, its log
//! fetched when it fails (`GET /api/jobs/{id}/logs`). A job lost with its node (Ray's
//! `JOB_SUPERVISOR_ACTOR_DIED` or `…_UNKNOWN_FAILURE`) is submitted once more.
//!
//! The job directories must be on storage every node sees at the same path (NFS, a
//! shared volume under KubeRay): the job reads its files in and writes its files out
//! there, and the stage loop imports them once the job has ended.

use super::{Executor, InProcess, JobFailure, JobFailureKind};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// How to reach the cluster and what each job runs with.
#[derive(Debug, Clone, PartialEq)]
pub struct RaySettings {
    /// The dashboard's address, e.g. `http://127.0.0.1:8265`.
    pub address: String,
    /// The command before `DIR`: the `ogr` binary (as the nodes see it) and `branch run`.
    pub program: Vec<String>,
    /// Arguments after `DIR` (the VLM backend the jobs use).
    pub args: Vec<String>,
    /// CPUs reserved for each job.
    pub cpus: f64,
    /// GPUs reserved for each job.
    pub gpus: f64,
    /// Time between status polls.
    pub poll: Duration,
    /// How long the cluster may stay unreachable before the jobs are given up.
    pub patience: Duration,
}

/// Why the cluster could not be asked.
#[derive(Debug, thiserror::Error)]
pub enum RayError {
    /// The HTTP request failed or was refused.
    #[error("{url}: {message}")]
    Http {
        /// The endpoint.
        url: String,
        /// What went wrong (with the server's reply where it sent one).
        message: String,
    },
    /// The reply was not the JSON the API documents.
    #[error("{url}: unexpected reply: {message}")]
    Reply {
        /// The endpoint.
        url: String,
        /// What was missing.
        message: String,
    },
}

/// Submits jobs to a Ray cluster.
#[derive(Debug, Clone)]
pub struct Ray {
    settings: RaySettings,
    agent: ureq::Agent,
}

/// The state of a submitted job, as the API reports it.
#[derive(Debug, Clone, PartialEq)]
struct JobState {
    status: String,
    message: String,
    error_type: String,
}

/// Ray's error types for a job whose supervisor went away with its node.
const LOST: [&str; 2] = [
    "JOB_SUPERVISOR_ACTOR_DIED",
    "JOB_SUPERVISOR_ACTOR_UNKNOWN_FAILURE",
];

/// Log characters kept in a failure's message.
const LOG_TAIL: usize = 2000;

/// `s` quoted for a POSIX shell.
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The last `n` characters of `s`.
fn tail(s: &str, n: usize) -> &str {
    if n == 0 {
        return "";
    }
    let start = s.char_indices().rev().nth(n - 1).map_or(0, |(i, _)| i);
    &s[start..]
}

impl Ray {
    /// An executor for the cluster of `settings`.
    pub fn new(settings: RaySettings) -> Ray {
        let agent = ureq::AgentBuilder::new()
            .timeout_connect(Duration::from_secs(5))
            .timeout(Duration::from_secs(30))
            .build();
        Ray { settings, agent }
    }

    fn url(&self, path: &str) -> String {
        format!("{}{path}", self.settings.address.trim_end_matches('/'))
    }

    fn request(&self, method: &str, path: &str, body: Option<Value>) -> Result<Value, RayError> {
        let url = self.url(path);
        let req = self.agent.request(method, &url);
        let resp = match body {
            Some(b) => req.send_json(b),
            None => req.call(),
        };
        let http = |message: String| RayError::Http {
            url: url.clone(),
            message,
        };
        let resp = resp.map_err(|e| match e {
            ureq::Error::Status(code, r) => http(format!(
                "HTTP {code}: {}",
                r.into_string().unwrap_or_default()
            )),
            ureq::Error::Transport(t) => http(t.to_string()),
        })?;
        resp.into_json().map_err(|e| RayError::Reply {
            url: url.clone(),
            message: e.to_string(),
        })
    }

    /// The API version the cluster speaks (`GET /api/version`): a check that the
    /// address is a Ray dashboard.
    pub fn version(&self) -> Result<String, RayError> {
        let v = self.request("GET", "/api/version", None)?;
        Ok(v["ray_version"].as_str().unwrap_or("unknown").to_string())
    }

    /// The entrypoint of the job in `dir`.
    fn entrypoint(&self, dir: &Path) -> String {
        let s = &self.settings;
        s.program
            .iter()
            .map(|a| quote(a))
            .chain(std::iter::once(quote(&dir.display().to_string())))
            .chain(s.args.iter().map(|a| quote(a)))
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// Submits the job in `dir`; returns its submission id.
    fn submit(&self, dir: &Path, attempt: u32) -> Result<String, RayError> {
        let nanos = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        let name = dir
            .iter()
            .rev()
            .take(2)
            .map(|c| c.to_string_lossy().to_string())
            .collect::<Vec<_>>();
        let id = format!(
            "ogr-{}-{}-a{attempt}-{nanos:x}",
            name.get(1).map_or("job", String::as_str),
            name.first().map_or("job", String::as_str)
        );
        let mut body = json!({
            "entrypoint": self.entrypoint(dir),
            "submission_id": id,
            "entrypoint_num_cpus": self.settings.cpus,
            "metadata": {"ogr_job_dir": dir.display().to_string()},
        });
        if self.settings.gpus > 0.0 {
            body["entrypoint_num_gpus"] = json!(self.settings.gpus);
        }
        let reply = self.request("POST", "/api/jobs/", Some(body))?;
        reply["submission_id"]
            .as_str()
            .or_else(|| reply["job_id"].as_str())
            .map(str::to_string)
            .ok_or_else(|| RayError::Reply {
                url: self.url("/api/jobs/"),
                message: format!("no submission_id in {reply}"),
            })
    }

    fn state(&self, id: &str) -> Result<JobState, RayError> {
        let v = self.request("GET", &format!("/api/jobs/{id}"), None)?;
        let text = |k: &str| v[k].as_str().unwrap_or("").to_string();
        let status = text("status");
        if status.is_empty() {
            return Err(RayError::Reply {
                url: self.url(&format!("/api/jobs/{id}")),
                message: format!("no status in {v}"),
            });
        }
        Ok(JobState {
            status,
            message: text("message"),
            error_type: text("error_type"),
        })
    }

    fn logs(&self, id: &str) -> String {
        match self.request("GET", &format!("/api/jobs/{id}/logs"), None) {
            Ok(v) => tail(v["logs"].as_str().unwrap_or(""), LOG_TAIL).to_string(),
            Err(e) => format!("(logs unavailable: {e})"),
        }
    }

    /// Runs one job to its end: submits it, polls it, and submits it once more if it
    /// was lost with its node.
    fn run_one(&self, dir: &Path, attempt: u32) -> Result<(), JobFailure> {
        let unreachable = |e: RayError| JobFailure {
            kind: JobFailureKind::Unreachable,
            message: e.to_string(),
        };
        let id = self.submit(dir, attempt).map_err(unreachable)?;
        let mut last_ok = Instant::now();
        loop {
            std::thread::sleep(self.settings.poll);
            let st = match self.state(&id) {
                Ok(st) => {
                    last_ok = Instant::now();
                    st
                }
                // A poll that fails within the patience is retried.
                Err(_) if last_ok.elapsed() < self.settings.patience => continue,
                Err(e) => return Err(unreachable(e)),
            };
            match st.status.as_str() {
                "PENDING" | "RUNNING" => continue,
                "SUCCEEDED" => return Ok(()),
                "FAILED" if LOST.contains(&st.error_type.as_str()) && attempt == 0 => {
                    return self.run_one(dir, attempt + 1);
                }
                status => {
                    let kind = match status {
                        "STOPPED" => JobFailureKind::Stopped,
                        _ if LOST.contains(&st.error_type.as_str()) => JobFailureKind::Lost,
                        _ => JobFailureKind::Failed,
                    };
                    return Err(JobFailure {
                        kind,
                        message: format!(
                            "ray job {id} {status} ({}{}); log tail:\n{}",
                            st.error_type,
                            if st.message.is_empty() {
                                String::new()
                            } else {
                                format!(": {}", st.message)
                            },
                            self.logs(&id)
                        ),
                    });
                }
            }
        }
    }
}

impl Executor for Ray {
    fn name(&self) -> &'static str {
        "ray"
    }

    fn execute(
        &self,
        jobs: &[PathBuf],
        _in_process: &InProcess<'_>,
    ) -> Vec<Result<(), JobFailure>> {
        // Every job is submitted at once and followed on its own thread; Ray queues
        // those its CPUs cannot take yet.
        std::thread::scope(|scope| {
            let handles: Vec<_> = jobs
                .iter()
                .map(|dir| {
                    scope.spawn(move || {
                        let abs = std::path::absolute(dir).unwrap_or_else(|_| dir.clone());
                        self.run_one(&abs, 0)
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| {
                    h.join().unwrap_or_else(|_| {
                        Err(JobFailure {
                            kind: JobFailureKind::Failed,
                            message: "the thread following the job panicked".into(),
                        })
                    })
                })
                .collect()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ogr_agents::loopback::{read_request, write_response};
    use std::net::TcpListener;
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::Arc;

    #[test]
    fn entrypoints_quote_every_argument() {
        let ray = Ray::new(RaySettings {
            address: "http://127.0.0.1:1/".into(),
            program: vec!["/opt/o gr".into(), "branch".into(), "run".into()],
            args: vec!["--vlm".into(), "it's".into()],
            cpus: 1.0,
            gpus: 0.0,
            poll: Duration::from_millis(10),
            patience: Duration::ZERO,
        });
        assert_eq!(
            ray.entrypoint(Path::new("/runs/a b/jobs/stage1/branch0")),
            r"'/opt/o gr' 'branch' 'run' '/runs/a b/jobs/stage1/branch0' '--vlm' 'it'\''s'"
        );
        assert_eq!(ray.url("/api/jobs/"), "http://127.0.0.1:1/api/jobs/");
        assert_eq!(tail("abcdef", 2), "ef");
        assert_eq!(tail("ab", 5), "ab");
    }

    #[test]
    fn an_unreachable_cluster_fails_each_job_without_panicking() {
        // Port 1 on loopback: nothing listens, the connection is refused.
        let ray = Ray::new(RaySettings {
            address: "http://127.0.0.1:1".into(),
            program: vec!["ogr".into()],
            args: Vec::new(),
            cpus: 1.0,
            gpus: 0.0,
            poll: Duration::from_millis(10),
            patience: Duration::ZERO,
        });
        let unused = InProcess {
            threads: 1,
            run: &|_: &Path| Ok(()),
        };
        let r = ray.execute(&[PathBuf::from("/nonexistent/job")], &unused);
        assert_eq!(r.len(), 1);
        let f = r[0].clone().unwrap_err();
        assert_eq!(f.kind, JobFailureKind::Unreachable);
        assert!(f.message.contains("127.0.0.1:1/api/jobs/"), "{}", f.message);
    }

    /// A loopback server speaking the Job Submission API's submit, status and logs
    /// endpoints as documented: each submission's jobs end as `ends` says in turn (a
    /// status and an error type); it counts the submissions.
    fn cluster(ends: Vec<(&'static str, &'static str)>) -> (String, Arc<AtomicUsize>) {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let url = format!("http://{}", listener.local_addr().unwrap());
        let submitted = Arc::new(AtomicUsize::new(0));
        let count = submitted.clone();
        std::thread::spawn(move || {
            for stream in listener.incoming() {
                let Ok(mut stream) = stream else { return };
                let Some((line, _, body)) = read_request(&stream) else {
                    continue;
                };
                let path = line.split_whitespace().nth(1).unwrap_or("").to_string();
                let reply = if line.starts_with("POST /api/jobs/") {
                    let n = count.fetch_add(1, Ordering::SeqCst);
                    let req: Value = serde_json::from_slice(&body).unwrap();
                    assert_eq!(req["entrypoint_num_cpus"], 0.5);
                    assert!(req["entrypoint"]
                        .as_str()
                        .unwrap()
                        .contains("/jobs/stage1/branch0"));
                    json!({"job_id": format!("job{n}"), "submission_id": format!("sub{n}")})
                } else if path.ends_with("/logs") {
                    json!({"logs": "line one\nError: the reward does not compile\n"})
                } else if let Some(id) = path.strip_prefix("/api/jobs/sub") {
                    let n: usize = id.parse().unwrap();
                    let (status, error_type) = ends[n.min(ends.len() - 1)];
                    json!({"status": status, "message": "the end", "error_type": error_type})
                } else {
                    json!({"ray_version": "test"})
                };
                write_response(&mut stream, 200, &[], &reply.to_string());
            }
        });
        (url, submitted)
    }

    fn run_against(ends: Vec<(&'static str, &'static str)>) -> (Result<(), JobFailure>, usize) {
        let (url, submitted) = cluster(ends);
        let ray = Ray::new(RaySettings {
            address: url,
            program: vec!["ogr".into(), "branch".into(), "run".into()],
            args: Vec::new(),
            cpus: 0.5,
            gpus: 0.0,
            poll: Duration::from_millis(5),
            patience: Duration::from_secs(5),
        });
        let unused = InProcess {
            threads: 1,
            run: &|_: &Path| Ok(()),
        };
        let mut r = ray.execute(&[PathBuf::from("/runs/r/jobs/stage1/branch0")], &unused);
        (r.remove(0), submitted.load(Ordering::SeqCst))
    }

    #[test]
    fn a_job_lost_with_its_node_is_submitted_once_more() {
        let (r, submitted) = run_against(vec![
            ("FAILED", "JOB_SUPERVISOR_ACTOR_DIED"),
            ("SUCCEEDED", ""),
        ]);
        assert_eq!(r, Ok(()));
        assert_eq!(submitted, 2);
    }

    #[test]
    fn a_job_lost_twice_is_a_lost_branch_with_its_log() {
        let (r, submitted) = run_against(vec![("FAILED", "JOB_SUPERVISOR_ACTOR_DIED")]);
        let f = r.unwrap_err();
        assert_eq!((f.kind, submitted), (JobFailureKind::Lost, 2));
        assert!(f.message.contains("ray job sub1 FAILED"), "{}", f.message);
        assert!(
            f.message.contains("the reward does not compile"),
            "{}",
            f.message
        );
    }

    #[test]
    fn a_failed_job_is_not_retried_and_keeps_its_log() {
        let (r, submitted) = run_against(vec![("FAILED", "JOB_ENTRYPOINT_COMMAND_ERROR")]);
        let f = r.unwrap_err();
        assert_eq!((f.kind, submitted), (JobFailureKind::Failed, 1));
        assert!(
            f.message.contains("JOB_ENTRYPOINT_COMMAND_ERROR: the end"),
            "{}",
            f.message
        );
        assert!(f.message.contains("log tail:\nline one"), "{}", f.message);
    }

    #[test]
    fn a_stopped_job_is_a_stopped_branch() {
        let (r, submitted) = run_against(vec![("STOPPED", "")]);
        assert_eq!(
            (r.unwrap_err().kind, submitted),
            (JobFailureKind::Stopped, 1)
        );
    }
}
