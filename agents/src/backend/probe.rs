//! A short check of a backend before a long run: one text request, one with as many
//! frames of the size the run will send in its largest request (when it sends clips),
//! and one with a JSON schema when structured output is on. The run's preflight and
//! `ogr vlm check` both use it.

use crate::vlm::{
    CallKey, ImageNeed, Message, Part, Role, Sampling, Speaker, Vlm, VlmError, VlmRequest,
    VlmResponse,
};
use std::time::Duration;

/// What one probe request gave: the reply's latency and text, or the error.
pub type ProbeResult = Result<(Duration, String), VlmError>;

/// The outcome of [`probe`].
#[derive(Debug)]
pub struct ProbeReport {
    /// The backend's name (`openai:<model>`).
    pub backend: String,
    /// The text request.
    pub text: ProbeResult,
    /// The image request of the run's frames (None when not asked for).
    pub image: Option<ProbeResult>,
    /// The structured-output request (None when not asked for); a reply that is not
    /// the JSON asked for is an error here.
    pub structured: Option<ProbeResult>,
    /// The text request found no server at the address: the other requests were not
    /// sent (each would only wait through its retries for the same answer).
    pub no_server: bool,
}

impl ProbeReport {
    /// The first failure, if any request failed.
    pub fn first_error(&self) -> Option<&VlmError> {
        [
            Some(&self.text),
            self.image.as_ref(),
            self.structured.as_ref(),
        ]
        .into_iter()
        .flatten()
        .find_map(|r| r.as_ref().err())
    }
}

/// A 32×32 test image (four coloured quadrants) as PNG bytes.
pub fn test_png() -> Vec<u8> {
    test_frame(32, 32, 0)
}

/// A `width`×`height` test frame, the `k`-th of a clip (four coloured quadrants and a
/// bar whose place is `k`), as PNG bytes.
pub fn test_frame(width: u32, height: u32, k: usize) -> Vec<u8> {
    let (w, h) = (width.max(2) as usize, height.max(2) as usize);
    let bar = (k * 7) % w.max(1);
    let pixels = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            if x.abs_diff(bar) < (w / 32).max(1) {
                11
            } else {
                1 + u8::from(x >= w / 2) + 2 * u8::from(y >= h / 2)
            }
        })
        .collect();
    ogr_sim::render::Frame {
        width: w,
        height: h,
        pixels,
    }
    .png_bytes()
    .unwrap_or_default()
}

fn request(role: Role, parts: Vec<Part>, schema: Option<serde_json::Value>) -> VlmRequest {
    VlmRequest {
        role,
        system: "You are being checked for connectivity. Answer briefly.".into(),
        messages: vec![Message {
            role: Speaker::User,
            parts,
        }],
        sampling: Sampling {
            temperature: 0.0,
            seed: 0,
            max_tokens: 64,
        },
        response_schema: schema,
        key: CallKey::default(),
    }
}

/// Sends the text request, then the image request of `images` (that many frames of
/// that size, as a scorer's request sends them) when asked, then the schema request
/// when `structured`, to `vlm`; when no server answers the text request, nothing more.
pub fn probe(vlm: &dyn Vlm, images: Option<ImageNeed>, structured: bool) -> ProbeReport {
    let answer = |r: Result<VlmResponse, VlmError>| r.map(|r| (r.latency, r.text));
    let text = answer(vlm.call(&request(
        Role::Orchestrator,
        vec![Part::Text("Reply with the single word: ok".into())],
        None,
    )));
    let no_server = matches!(text, Err(VlmError::Unreachable { .. }));
    let images = images.filter(|_| !no_server);
    let structured = structured && !no_server;
    let image = images.map(|need| {
        let mut parts = vec![Part::Text(format!(
            "How many frames are attached? Reply with a number (they are {} of {}x{} px).",
            need.count, need.width, need.height
        ))];
        parts.extend(
            (0..need.count.max(1)).map(|k| Part::Png(test_frame(need.width, need.height, k))),
        );
        answer(vlm.call(&request(Role::Scorer, parts, None)))
    });
    let structured = structured.then(|| {
        let schema = serde_json::json!({
            "type": "object",
            "properties": {"ok": {"type": "boolean"}},
            "required": ["ok"],
        });
        let req = request(
            Role::Reflector,
            vec![Part::Text(
                "Reply with the JSON object {\"ok\": true} and nothing else.".into(),
            )],
            Some(schema),
        );
        answer(vlm.call(&req)).and_then(|(latency, text)| {
            let v = crate::parse::extract_json(&text).ok();
            match v.and_then(|v| v.get("ok").and_then(serde_json::Value::as_bool)) {
                Some(_) => Ok((latency, text)),
                None => Err(VlmError::Unanswerable {
                    backend: "structured output",
                    role: Role::Reflector,
                    message: format!(
                        "the reply is not the JSON object the schema asks for: `{}`",
                        text.chars().take(200).collect::<String>()
                    ),
                }),
            }
        })
    });
    ProbeReport {
        backend: vlm.name(),
        no_server,
        text,
        image,
        structured,
    }
}
