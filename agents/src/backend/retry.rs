//! When the HTTP client tries again: `Retry-After` (delta-seconds or an HTTP date,
//! RFC 9110 §10.2.3), and which 429 replies are no rate limit at all (an exhausted
//! quota or billing limit, which waiting cannot fix).

use ogr_sandbox::utc::{civil_from_days, days_from_civil};
use serde_json::Value;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// The wait a `Retry-After` value asks for at `now`: a number of seconds, or an HTTP
/// date (IMF-fixdate `Sun, 06 Nov 1994 08:49:37 GMT`, the obsolete RFC 850 form
/// `Sunday, 06-Nov-94 08:49:37 GMT` and asctime `Sun Nov  6 08:49:37 1994`); a date
/// in the past asks for no wait. `None` when the value is neither.
pub fn retry_after(value: &str, now: SystemTime) -> Option<Duration> {
    let v = value.trim();
    if let Ok(s) = v.parse::<f64>() {
        return (s.is_finite() && s >= 0.0).then(|| Duration::from_secs_f64(s.min(86_400.0)));
    }
    let at = http_date_secs(v)?;
    let now = now.duration_since(UNIX_EPOCH).ok()?.as_secs_f64();
    Some(Duration::from_secs_f64(
        (at as f64 - now).clamp(0.0, 86_400.0),
    ))
}

const MONTHS: [&str; 12] = [
    "Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec",
];
const DAYS: [&str; 7] = ["Thu", "Fri", "Sat", "Sun", "Mon", "Tue", "Wed"];

/// Seconds since the Unix epoch of an HTTP date in any of its three forms.
fn http_date_secs(v: &str) -> Option<i64> {
    let words: Vec<&str> = v.split([' ', ',', '-']).filter(|w| !w.is_empty()).collect();
    // IMF-fixdate / RFC 850: weekday day month year time GMT; asctime: weekday month
    // day time year.
    let (day, month, year, time) = match words.as_slice() {
        [_, d, m, y, t, "GMT"] => (*d, *m, *y, *t),
        [_, m, d, t, y] => (*d, *m, *y, *t),
        _ => return None,
    };
    let day: i64 = day.parse().ok()?;
    let month = MONTHS.iter().position(|m| *m == month)? as i64 + 1;
    let mut year: i64 = year.parse().ok()?;
    if year < 100 {
        // RFC 850's two-digit year: within 50 years of now (RFC 9110 §5.6.7).
        year += if year < 70 { 2000 } else { 1900 };
    }
    let hms: Vec<i64> = time.split(':').filter_map(|p| p.parse().ok()).collect();
    let [h, m, s] = hms.as_slice() else {
        return None;
    };
    if !(1..=31).contains(&day) || *h > 23 || *m > 59 || *s > 60 {
        return None;
    }
    Some(days_from_civil(year, month, day) * 86_400 + h * 3600 + m * 60 + s)
}

/// `t` as an IMF-fixdate (`Sun, 06 Nov 1994 08:49:37 GMT`), as a server writes
/// `Retry-After` or `Date`.
pub fn http_date(t: SystemTime) -> String {
    let secs = t.duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let (y, m, d) = civil_from_days(days);
    format!(
        "{}, {d:02} {} {y} {:02}:{:02}:{:02} GMT",
        DAYS[days.rem_euclid(7) as usize],
        MONTHS[(m - 1) as usize],
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// The error codes of a 429 that is no rate limit: the account's quota or billing
/// limit is spent (OpenAI's `insufficient_quota`, `billing_hard_limit_reached`), which
/// no wait fixes.
pub const NOT_RATE_LIMITS: [&str; 4] = [
    "insufficient_quota",
    "billing_hard_limit_reached",
    "billing_not_active",
    "access_terminated",
];

/// Whether a 429's body names one of [`NOT_RATE_LIMITS`] (as `error.code` or
/// `error.type`, or anywhere in a body that is not JSON).
pub fn is_quota_error(body: &str) -> bool {
    let named = |s: &str| NOT_RATE_LIMITS.contains(&s);
    match serde_json::from_str::<Value>(body) {
        Ok(v) => {
            let e = v.get("error").unwrap_or(&v);
            ["code", "type"]
                .iter()
                .any(|k| e.get(*k).and_then(Value::as_str).is_some_and(named))
        }
        Err(_) => NOT_RATE_LIMITS.iter().any(|c| body.contains(c)),
    }
}
