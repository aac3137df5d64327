//! The XML-RPC subset ROS 1 speaks between nodes and the master: values (int, boolean,
//! string, double, array), calls and responses over HTTP/1.0 on plain TCP, and a
//! server that answers each request on its own thread.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::time::Duration;

/// An XML-RPC value.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// `<int>` / `<i4>`.
    Int(i64),
    /// `<boolean>`.
    Bool(bool),
    /// `<string>` (or untyped text).
    Str(String),
    /// `<double>`.
    Double(f64),
    /// `<array>`.
    Array(Vec<Value>),
}

impl Value {
    /// The text of a string value.
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }
    /// The items of an array value.
    pub fn as_array(&self) -> Option<&[Value]> {
        match self {
            Value::Array(a) => Some(a),
            _ => None,
        }
    }
    /// An integer value.
    pub fn as_int(&self) -> Option<i64> {
        match self {
            Value::Int(i) => Some(*i),
            _ => None,
        }
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn unescape(s: &str) -> String {
    s.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&apos;", "'")
        .replace("&amp;", "&")
}

fn write_value(out: &mut String, v: &Value) {
    out.push_str("<value>");
    match v {
        Value::Int(i) => out.push_str(&format!("<int>{i}</int>")),
        Value::Bool(b) => out.push_str(&format!("<boolean>{}</boolean>", u8::from(*b))),
        Value::Str(s) => out.push_str(&format!("<string>{}</string>", escape(s))),
        Value::Double(d) => out.push_str(&format!("<double>{d}</double>")),
        Value::Array(a) => {
            out.push_str("<array><data>");
            a.iter().for_each(|x| write_value(out, x));
            out.push_str("</data></array>");
        }
    }
    out.push_str("</value>");
}

/// A `methodCall` document.
pub fn call_xml(method: &str, params: &[Value]) -> String {
    let mut out =
        format!("<?xml version=\"1.0\"?><methodCall><methodName>{method}</methodName><params>");
    for p in params {
        out.push_str("<param>");
        write_value(&mut out, p);
        out.push_str("</param>");
    }
    out.push_str("</params></methodCall>");
    out
}

/// A `methodResponse` document with one value.
pub fn response_xml(v: &Value) -> String {
    let mut out = String::from("<?xml version=\"1.0\"?><methodResponse><params><param>");
    write_value(&mut out, v);
    out.push_str("</param></params></methodResponse>");
    out
}

/// A cursor over XML text: tags and the text between them.
struct Xml<'a> {
    s: &'a str,
}

impl<'a> Xml<'a> {
    fn skip_ws(&mut self) {
        self.s = self.s.trim_start();
    }
    /// The next tag's name (`/name` for a closing tag) without consuming it.
    fn peek_tag(&mut self) -> Option<&'a str> {
        self.skip_ws();
        let rest = self.s.strip_prefix('<')?;
        let end = rest.find('>')?;
        Some(
            rest[..end]
                .trim_end_matches('/')
                .split_whitespace()
                .next()
                .unwrap_or(""),
        )
    }
    fn open(&mut self, name: &str) -> Result<bool, String> {
        self.skip_ws();
        let self_closing = format!("<{name}/>");
        if let Some(rest) = self.s.strip_prefix(self_closing.as_str()) {
            self.s = rest;
            return Ok(false);
        }
        let tag = format!("<{name}>");
        match self.s.strip_prefix(tag.as_str()) {
            Some(rest) => {
                self.s = rest;
                Ok(true)
            }
            None => Err(format!("expected <{name}> at `{}`", preview(self.s))),
        }
    }
    fn close(&mut self, name: &str) -> Result<(), String> {
        self.skip_ws();
        let tag = format!("</{name}>");
        match self.s.strip_prefix(tag.as_str()) {
            Some(rest) => {
                self.s = rest;
                Ok(())
            }
            None => Err(format!("expected </{name}> at `{}`", preview(self.s))),
        }
    }
    /// Raw text up to the next `<`.
    fn text(&mut self) -> String {
        let end = self.s.find('<').unwrap_or(self.s.len());
        let t = unescape(&self.s[..end]);
        self.s = &self.s[end..];
        t
    }
    fn skip_prolog(&mut self) {
        self.skip_ws();
        if self.s.starts_with("<?") {
            if let Some(e) = self.s.find("?>") {
                self.s = &self.s[e + 2..];
            }
        }
    }

    fn value(&mut self) -> Result<Value, String> {
        if !self.open("value")? {
            return Ok(Value::Str(String::new()));
        }
        let raw_start = self.s;
        let v = match self.peek_tag() {
            Some("/value") | None => {
                self.s = raw_start;
                Value::Str(self.text())
            }
            Some(tag) => {
                let tag = tag.to_string();
                if !self.open(&tag)? {
                    Value::Str(String::new())
                } else {
                    let v = match tag.as_str() {
                        "int" | "i4" | "i8" => {
                            let t = self.text();
                            Value::Int(t.trim().parse().map_err(|_| format!("bad int `{t}`"))?)
                        }
                        "boolean" => Value::Bool(self.text().trim() == "1"),
                        "string" => Value::Str(self.text()),
                        "double" => {
                            let t = self.text();
                            Value::Double(
                                t.trim().parse().map_err(|_| format!("bad double `{t}`"))?,
                            )
                        }
                        "array" => {
                            let mut items = Vec::new();
                            if self.open("data")? {
                                while self.peek_tag() == Some("value") {
                                    items.push(self.value()?);
                                }
                                self.close("data")?;
                            }
                            Value::Array(items)
                        }
                        other => return Err(format!("unsupported XML-RPC type <{other}>")),
                    };
                    self.close(&tag)?;
                    v
                }
            }
        };
        self.close("value")?;
        Ok(v)
    }

    fn params(&mut self) -> Result<Vec<Value>, String> {
        let mut out = Vec::new();
        if self.open("params")? {
            while self.peek_tag() == Some("param") {
                self.open("param")?;
                out.push(self.value()?);
                self.close("param")?;
            }
            self.close("params")?;
        }
        Ok(out)
    }
}

fn preview(s: &str) -> String {
    s.chars().take(40).collect()
}

/// Parses a `methodCall`: the method's name and its parameters.
pub fn parse_call(xml: &str) -> Result<(String, Vec<Value>), String> {
    let mut x = Xml { s: xml };
    x.skip_prolog();
    x.open("methodCall")?;
    x.open("methodName")?;
    let name = x.text().trim().to_string();
    x.close("methodName")?;
    let params = if x.peek_tag() == Some("params") {
        x.params()?
    } else {
        Vec::new()
    };
    Ok((name, params))
}

/// Parses a `methodResponse`: its one value, or the fault's text.
pub fn parse_response(xml: &str) -> Result<Value, String> {
    let mut x = Xml { s: xml };
    x.skip_prolog();
    x.open("methodResponse")?;
    if x.peek_tag() == Some("fault") {
        return Err(format!("XML-RPC fault: {}", preview(x.s)));
    }
    x.params()?
        .into_iter()
        .next()
        .ok_or_else(|| "a response without a value".to_string())
}

/// `host:port` of an `http://host:port/` URI.
pub fn host_port(uri: &str) -> Result<&str, String> {
    let rest = uri
        .strip_prefix("http://")
        .ok_or_else(|| format!("`{uri}` is not an http:// URI"))?;
    Ok(rest.split('/').next().unwrap_or(rest))
}

/// Calls `method` on the XML-RPC server at `uri` (`http://host:port/`).
pub fn call(uri: &str, method: &str, params: &[Value]) -> Result<Value, String> {
    let addr = host_port(uri)?;
    let mut stream = TcpStream::connect(addr).map_err(|e| format!("connecting to {uri}: {e}"))?;
    stream.set_read_timeout(Some(Duration::from_secs(10))).ok();
    let body = call_xml(method, params);
    let req = format!(
        "POST / HTTP/1.0\r\nHost: {addr}\r\nContent-Type: text/xml\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    );
    stream
        .write_all(req.as_bytes())
        .map_err(|e| format!("calling {method} on {uri}: {e}"))?;
    let mut reply = String::new();
    stream
        .read_to_string(&mut reply)
        .map_err(|e| format!("reading {method}'s reply from {uri}: {e}"))?;
    let body = reply
        .split_once("\r\n\r\n")
        .map(|(_, b)| b)
        .ok_or_else(|| format!("{uri} answered {method} with no HTTP body"))?;
    parse_response(body).map_err(|e| format!("{method} on {uri}: {e}"))
}

/// Reads one HTTP request's body.
fn read_request(stream: &TcpStream) -> Result<String, String> {
    let mut r = BufReader::new(stream);
    let mut len = 0usize;
    loop {
        let mut line = String::new();
        if r.read_line(&mut line).map_err(|e| e.to_string())? == 0 {
            return Err("connection closed in the headers".into());
        }
        let line = line.trim_end();
        if line.is_empty() {
            break;
        }
        if let Some((k, v)) = line.split_once(':') {
            if k.eq_ignore_ascii_case("content-length") {
                len = v
                    .trim()
                    .parse()
                    .map_err(|_| format!("bad Content-Length `{v}`"))?;
            }
        }
    }
    let mut body = vec![0u8; len];
    r.read_exact(&mut body).map_err(|e| e.to_string())?;
    String::from_utf8(body).map_err(|_| "a body that is not UTF-8".into())
}

/// Serves XML-RPC on `listener` until the process ends: each request on its own
/// thread, answered by `handler(method, params)`.
pub fn serve<F>(listener: TcpListener, handler: F)
where
    F: Fn(&str, &[Value]) -> Value + Send + Sync + 'static,
{
    let handler = std::sync::Arc::new(handler);
    std::thread::spawn(move || {
        for stream in listener.incoming().flatten() {
            let handler = handler.clone();
            std::thread::spawn(move || {
                let mut stream = stream;
                let answer = match read_request(&stream).and_then(|b| parse_call(&b)) {
                    Ok((m, p)) => handler(&m, &p),
                    Err(e) => Value::Array(vec![Value::Int(-1), Value::Str(e), Value::Int(0)]),
                };
                let body = response_xml(&answer);
                let reply = format!(
                    "HTTP/1.0 200 OK\r\nContent-Type: text/xml\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                    body.len()
                );
                stream.write_all(reply.as_bytes()).ok();
            });
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calls_and_responses_round_trip() {
        let params = vec![
            Value::Str("/node".into()),
            Value::Array(vec![Value::Array(vec![Value::Str("TCPROS".into())])]),
            Value::Int(-3),
            Value::Str("a<b&c".into()),
        ];
        let (m, p) = parse_call(&call_xml("requestTopic", &params)).unwrap();
        assert_eq!(m, "requestTopic");
        assert_eq!(p, params);
        let v = Value::Array(vec![
            Value::Int(1),
            Value::Str(String::new()),
            Value::Bool(true),
        ]);
        assert_eq!(parse_response(&response_xml(&v)).unwrap(), v);
        // Python's marshaller: untyped text, whitespace between elements.
        let py = "<?xml version='1.0'?>\n<methodResponse>\n<params>\n<param>\n<value><array><data>\n<value><i4>1</i4></value>\n<value>hello</value>\n<value><array><data>\n</data></array></value>\n</data></array></value>\n</param>\n</params>\n</methodResponse>\n";
        let v = parse_response(py).unwrap();
        assert_eq!(
            v,
            Value::Array(vec![
                Value::Int(1),
                Value::Str("hello".into()),
                Value::Array(vec![])
            ])
        );
        assert!(
            parse_response("<methodResponse><params><param><value><int>x</int></value>")
                .unwrap_err()
                .contains("bad int")
        );
    }
}
