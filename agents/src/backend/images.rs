//! What a server accepts of a request's images, learned from its refusals, and a
//! request cut to fit: fewer frames (the first and the last kept, the rest spread
//! evenly), smaller frames, or none — the behaviour summary in the prompt's text then
//! stands for them, and a note in the prompt says so.
//!
//! The refusals read (status and words, as the servers send them):
//!
//! | server | refusal | read as |
//! |---|---|---|
//! | vLLM, text-only model | 400 "… is not a multimodal model" | no images |
//! | vLLM, `--limit-mm-per-prompt '{"image": k}'` | 400 "At most k image(s) may be provided in one prompt." | at most k |
//! | Ollama, text-only model | 500 "this model is missing data required for image input" | no images |
//! | llama.cpp without `--mmproj` | 500 "image input is not supported …" | no images |
//! | OpenAI, text-only model | 400 "… image_url is only supported by certain models" | no images |
//! | a proxy's body limit (nginx `client_max_body_size`) | 413 | smaller frames |

use crate::vlm::{Message, Part, Speaker, VlmError, VlmRequest, CONTEXT_LIMIT_WORDS};

/// The smallest longer side frames are shrunk to; past it, fewer frames are sent.
pub const MIN_SIDE: u32 = 64;

/// What a refusal said about the request's images.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageRefusal {
    /// The model takes no images at all.
    NoImages,
    /// Too many images in one request (the limit, when the server named it).
    TooMany(Option<usize>),
    /// The request, or an image, is too large.
    TooLarge,
}

/// Words of servers whose model takes no images.
pub const NO_IMAGE_WORDS: [&str; 6] = [
    "is not a multimodal model",
    "missing data required for image input",
    "image input is not supported",
    "does not support image",
    "image_url is only supported by certain models",
    "at most 0 image(s)",
];

/// The refusal a reply of `status` with `body` states about images, if it is one (a
/// refusal of the context's size is not: see [`VlmError::is_context_limit`]).
pub fn refusal(status: u16, body: &str) -> Option<ImageRefusal> {
    if status < 400 || status == 429 {
        return None;
    }
    let b = body.to_ascii_lowercase();
    if CONTEXT_LIMIT_WORDS.iter().any(|w| b.contains(w)) {
        return None;
    }
    if NO_IMAGE_WORDS.iter().any(|w| b.contains(w)) {
        return Some(ImageRefusal::NoImages);
    }
    if let Some(at) = b.find("at most ") {
        let rest = &b[at + "at most ".len()..];
        let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
        if rest[digits.len()..].trim_start().starts_with("image") {
            return Some(ImageRefusal::TooMany(digits.parse().ok()));
        }
    }
    if status == 413 || (b.contains("image") && b.contains("too large")) {
        return Some(ImageRefusal::TooLarge);
    }
    None
}

/// The limits a server has shown on a request's images (none known: everything sent).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ImageLimits {
    /// Most images in one request (0: the model takes none).
    pub max_images: Option<usize>,
    /// Longest side of a frame, in pixels.
    pub max_side: Option<u32>,
    /// The server's words that set the limits (the last refusal, shortened).
    pub reason: Option<String>,
}

/// Said in a prompt whose frames were all left out.
pub const NO_FRAMES_NOTE: &str = "(No frames are attached: the model behind this server takes no images. Judge the clip from the behaviour summary and the numbers in the context block.)";

impl ImageLimits {
    /// Whether no limit is known.
    pub fn is_none(&self) -> bool {
        self.max_images.is_none() && self.max_side.is_none()
    }

    /// Whether the server takes no images at all.
    pub fn text_only(&self) -> bool {
        self.max_images == Some(0)
    }

    /// Tightens the limits after `refusal` of a request that sent `sent` images whose
    /// longest side was `side` pixels: no images; at most the number named (fewer than
    /// were sent); frames of half the side, down to [`MIN_SIDE`], then half as many.
    /// Returns whether the next request will be smaller (false: nothing left to cut).
    pub fn tighten(&mut self, refusal: ImageRefusal, sent: usize, side: u32, words: &str) -> bool {
        if sent == 0 {
            return false;
        }
        let before = (self.max_images, self.max_side);
        let fewer = |n: usize| Some(self.max_images.map_or(n, |m| m.min(n)));
        match refusal {
            ImageRefusal::NoImages => self.max_images = Some(0),
            ImageRefusal::TooMany(k) => {
                self.max_images = fewer(k.unwrap_or(sent / 2).min(sent - 1));
            }
            ImageRefusal::TooLarge if side / 2 >= MIN_SIDE => {
                self.max_side = Some(self.max_side.map_or(side / 2, |m| m.min(side / 2)));
            }
            ImageRefusal::TooLarge => self.max_images = fewer(sent / 2),
        }
        self.reason = Some(words.chars().take(200).collect());
        before != (self.max_images, self.max_side)
    }

    /// What a run does under these limits, for its warning.
    pub fn describe(&self) -> String {
        let mut s = match (self.max_images, self.max_side) {
            (Some(0), _) => {
                "the model takes no images: clips are scored (and stages planned) from their behaviour summaries as text".to_string()
            }
            (Some(n), Some(px)) => {
                format!("at most {n} image(s) a request, frames shrunk to {px} px on their longer side")
            }
            (Some(n), None) => {
                format!("at most {n} image(s) a request: the rest of a clip's frames are left out")
            }
            (None, Some(px)) => format!("frames shrunk to {px} px on their longer side"),
            (None, None) => "every frame sent as rendered".to_string(),
        };
        if let Some(r) = &self.reason {
            s.push_str(&format!(" (the server said: {})", r.trim()));
        }
        s
    }

    /// `req` cut to these limits, or None when it already fits: images beyond
    /// `max_images` left out (the kept ones spread over each message's frames, the
    /// first and the last among them), the rest shrunk to `max_side`, and a note in
    /// every message whose frames all went.
    pub fn apply(&self, req: &VlmRequest) -> Option<VlmRequest> {
        let total = req.image_count();
        if total == 0 || self.is_none() {
            return None;
        }
        let keep_total = self.max_images.unwrap_or(total).min(total);
        let picks = ogr_sim::render::key_frame_picks(total, keep_total);
        let mut changed = keep_total < total;
        let mut k = 0;
        let mut out = req.clone();
        for m in &mut out.messages {
            let had = m.image_count();
            let mut parts = Vec::with_capacity(m.parts.len());
            for p in std::mem::take(&mut m.parts) {
                match p {
                    Part::Png(png) => {
                        let kept = picks.contains(&k);
                        k += 1;
                        if !kept {
                            continue;
                        }
                        match self.max_side.and_then(|s| shrink_png(&png, s)) {
                            Some(small) => {
                                changed = true;
                                parts.push(Part::Png(small));
                            }
                            None => parts.push(Part::Png(png)),
                        }
                    }
                    text => parts.push(text),
                }
            }
            m.parts = parts;
            if had > 0 && m.image_count() == 0 && m.role == Speaker::User {
                m.parts.push(Part::Text(NO_FRAMES_NOTE.into()));
            }
        }
        changed.then_some(out)
    }
}

/// Width and height of a PNG, from its header (None when it is not a PNG).
pub fn png_size(bytes: &[u8]) -> Option<(u32, u32)> {
    if bytes.len() < 24 || &bytes[..8] != b"\x89PNG\r\n\x1a\n" || &bytes[12..16] != b"IHDR" {
        return None;
    }
    let be = |i: usize| u32::from_be_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    Some((be(16), be(20)))
}

/// The longest side of any image of `messages`, in pixels (0 when none is a PNG).
pub fn largest_side(messages: &[Message]) -> u32 {
    messages
        .iter()
        .flat_map(|m| &m.parts)
        .filter_map(|p| match p {
            Part::Png(b) => png_size(b).map(|(w, h)| w.max(h)),
            Part::Text(_) => None,
        })
        .max()
        .unwrap_or(0)
}

/// `png` shrunk by a whole factor so that its longer side is at most `max_side`
/// (each pixel the mean of the block it stands for); None when it is already that
/// small or cannot be decoded.
pub fn shrink_png(png: &[u8], max_side: u32) -> Option<Vec<u8>> {
    let (w, h) = png_size(png)?;
    if w.max(h) <= max_side || max_side == 0 {
        return None;
    }
    let f = w.max(h).div_ceil(max_side) as usize;
    let mut decoder = ::png::Decoder::new(std::io::Cursor::new(png));
    decoder.set_transformations(::png::Transformations::normalize_to_color8());
    let mut reader = decoder.read_info().ok()?;
    let mut buf = vec![0; reader.output_buffer_size()?];
    let info = reader.next_frame(&mut buf).ok()?;
    let channels = info.color_type.samples();
    let (w, h) = (info.width as usize, info.height as usize);
    let (nw, nh) = (w.div_ceil(f), h.div_ceil(f));
    let mut out = vec![0u8; nw * nh * channels];
    for y in 0..nh {
        for x in 0..nw {
            for c in 0..channels {
                let (mut sum, mut n) = (0usize, 0usize);
                for yy in y * f..((y + 1) * f).min(h) {
                    for xx in x * f..((x + 1) * f).min(w) {
                        sum += buf[yy * info.line_size + xx * channels + c] as usize;
                        n += 1;
                    }
                }
                out[(y * nw + x) * channels + c] = (sum / n.max(1)) as u8;
            }
        }
    }
    let mut bytes = Vec::new();
    let mut enc = ::png::Encoder::new(&mut bytes, nw as u32, nh as u32);
    enc.set_color(info.color_type);
    enc.set_depth(::png::BitDepth::Eight);
    let mut wr = enc.write_header().ok()?;
    wr.write_image_data(&out).ok()?;
    wr.finish().ok()?;
    Some(bytes)
}

impl VlmError {
    /// What the server's refusal says about the request's images, if it is one
    /// ([`refusal`]): a request with fewer, smaller or no images may be answered.
    pub fn image_refusal(&self) -> Option<ImageRefusal> {
        match self {
            VlmError::Status { status, body, .. } => refusal(*status, body),
            _ => None,
        }
    }
}
