//! TCPROS, ROS 1's topic transport: a connection header (`key=value` fields, each
//! length-prefixed, the whole block length-prefixed) each way, then length-prefixed
//! messages from publisher to subscriber.

use std::collections::HashMap;
use std::io::{Read, Write};

/// Writes a connection header of `fields`.
pub fn write_header(w: &mut impl Write, fields: &[(&str, &str)]) -> std::io::Result<()> {
    let mut block = Vec::new();
    for (k, v) in fields {
        let f = format!("{k}={v}");
        block.extend_from_slice(&(f.len() as u32).to_le_bytes());
        block.extend_from_slice(f.as_bytes());
    }
    write_frame(w, &block)
}

/// Reads a connection header (at most 1 MiB).
pub fn read_header(r: &mut impl Read) -> Result<HashMap<String, String>, String> {
    let block = read_frame(r, 1 << 20)?;
    let mut fields = HashMap::new();
    let mut rest = &block[..];
    while !rest.is_empty() {
        let (len, tail) = rest.split_at_checked(4).ok_or("a header field cut short")?;
        let n = u32::from_le_bytes(len.try_into().unwrap_or_default()) as usize;
        let (field, tail) = tail.split_at_checked(n).ok_or("a header field cut short")?;
        let text = String::from_utf8_lossy(field);
        let (k, v) = text.split_once('=').ok_or("a header field without `=`")?;
        fields.insert(k.to_string(), v.to_string());
        rest = tail;
    }
    Ok(fields)
}

/// Writes one length-prefixed frame.
pub fn write_frame(w: &mut impl Write, body: &[u8]) -> std::io::Result<()> {
    let mut buf = Vec::with_capacity(body.len() + 4);
    buf.extend_from_slice(&(body.len() as u32).to_le_bytes());
    buf.extend_from_slice(body);
    w.write_all(&buf)
}

/// Reads one length-prefixed frame of at most `max` bytes.
pub fn read_frame(r: &mut impl Read, max: usize) -> Result<Vec<u8>, String> {
    let mut len = [0u8; 4];
    r.read_exact(&mut len).map_err(|e| e.to_string())?;
    let n = u32::from_le_bytes(len) as usize;
    if n > max {
        return Err(format!("a frame of {n} bytes (at most {max})"));
    }
    let mut body = vec![0u8; n];
    r.read_exact(&mut body).map_err(|e| e.to_string())?;
    Ok(body)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers_round_trip() {
        let mut b = Vec::new();
        write_header(
            &mut b,
            &[
                ("topic", "/a"),
                ("md5sum", "*"),
                ("message_definition", "x=1\n"),
            ],
        )
        .unwrap();
        let h = read_header(&mut &b[..]).unwrap();
        assert_eq!(h["topic"], "/a");
        assert_eq!(h["message_definition"], "x=1\n");
        assert!(read_header(&mut &b[..b.len() - 1]).is_err());
    }
}
