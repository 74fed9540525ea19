//! Minimal JSON for the recording: writing messages on the writer thread, and a fast,
//! exact, panic-free reader for the flat objects of the per-tick topics.
//!
//! Why not serde_json for everything: its default float parser is not guaranteed to
//! round-trip (the `float_roundtrip` feature would change it for the whole workspace),
//! it cannot tell *which* field holds a `NaN` token, and building a `Value` map per
//! message is the slowest part of reading an hour-long recording. Numbers here are
//! written by `ryu` (shortest round-trip form) and parsed by `str::parse::<f64>`
//! (correctly rounded), so every finite f64 survives a write/read cycle bit for bit.

use serde_json::{Map, Number, Value};
use std::borrow::Cow;

/// Appends `v` as a JSON number (caller guarantees it is finite).
pub(crate) fn push_f64(out: &mut Vec<u8>, v: f64) {
    let mut b = ryu::Buffer::new();
    out.extend_from_slice(b.format_finite(v).as_bytes());
}

/// Appends an unsigned integer.
pub(crate) fn push_u64(out: &mut Vec<u8>, v: u64) {
    let mut buf = [0u8; 20];
    let mut i = buf.len();
    let mut n = v;
    loop {
        i -= 1;
        buf[i] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    out.extend_from_slice(&buf[i..]);
}

/// Appends `s` as a JSON string literal (quotes and escapes included).
pub(crate) fn push_str(out: &mut Vec<u8>, s: &str) {
    out.push(b'"');
    for &c in s.as_bytes() {
        match c {
            b'"' => out.extend_from_slice(b"\\\""),
            b'\\' => out.extend_from_slice(b"\\\\"),
            b'\n' => out.extend_from_slice(b"\\n"),
            b'\r' => out.extend_from_slice(b"\\r"),
            b'\t' => out.extend_from_slice(b"\\t"),
            0..=0x1f => {
                const HEX: &[u8; 16] = b"0123456789abcdef";
                out.extend_from_slice(b"\\u00");
                out.push(HEX[(c >> 4) as usize]);
                out.push(HEX[(c & 15) as usize]);
            }
            _ => out.push(c),
        }
    }
    out.push(b'"');
}

/// One scalar value of a flat object, as the per-tick decoders need it.
#[derive(Debug)]
pub(crate) enum Scalar<'a> {
    /// A number; `text` is its JSON token, `int` its value when written as a
    /// non-negative integer (no sign, fraction or exponent) that fits in u64.
    Num { value: f64, text: &'a str, int: Option<u64> },
    /// A string.
    Str(Cow<'a, str>),
    /// `true` / `false`.
    Bool(bool),
    /// `null`.
    Null,
    /// A nested object or array (skipped).
    Nested,
    /// `NaN`, `Infinity`, `-Infinity`: not JSON, but what Python's `json.dumps` and
    /// others write for a non-finite float. Reported as such, never read as a number.
    NonFinite(&'static str),
}

impl Scalar<'_> {
    /// The number as an unsigned integer, if it is written as one (no fraction,
    /// no exponent, no sign).
    pub(crate) fn as_u64(&self) -> Option<u64> {
        match self {
            Scalar::Num { int: Some(i), .. } => Some(*i),
            Scalar::Num { value, .. } if value.fract() == 0.0 && *value >= 0.0 && *value < 9.007_199_254_740_992e15 => {
                // Written as 3.0 or 3e0: still an exact non-negative integer.
                Some(*value as u64)
            }
            _ => None,
        }
    }
}

/// A parse error: byte position in the message and what was wrong; `field` is the key
/// whose value was being read, when known.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct JsonError {
    pub pos: usize,
    pub field: Option<String>,
    pub detail: String,
}

type JResult<T> = Result<T, JsonError>;

/// Cursor over one JSON text. The text is checked to be UTF-8 once, up front;
/// keys and tokens are then slices of it (cut at ASCII delimiters, so always on
/// character boundaries).
pub(crate) struct Parser<'a> {
    s: &'a str,
    b: &'a [u8],
    pub(crate) pos: usize,
    bad_utf8: Option<usize>,
}

/// Powers of ten exactly representable as f64 (Clinger's fast path).
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20,
    1e21, 1e22,
];

impl<'a> Parser<'a> {
    pub(crate) fn new(b: &'a [u8]) -> Self {
        match std::str::from_utf8(b) {
            Ok(s) => Parser { s, b, pos: 0, bad_utf8: None },
            Err(e) => Parser { s: "", b: &[], pos: 0, bad_utf8: Some(e.valid_up_to()) },
        }
    }

    /// Fails if the text was not UTF-8 (checked at every entry point).
    fn utf8(&self) -> JResult<()> {
        match self.bad_utf8 {
            None => Ok(()),
            Some(at) => Err(JsonError { pos: at, field: None, detail: "message is not valid UTF-8".into() }),
        }
    }

    fn slice(&self, start: usize, end: usize) -> JResult<&'a str> {
        match self.s.get(start..end) {
            Some(t) => Ok(t),
            None => self.err("text is not valid UTF-8"),
        }
    }

    fn err<T>(&self, detail: impl Into<String>) -> JResult<T> {
        Err(JsonError { pos: self.pos, field: None, detail: detail.into() })
    }

    #[inline]
    fn ws(&mut self) {
        while let Some(&c) = self.b.get(self.pos) {
            if c == b' ' || c == b'\n' || c == b'\r' || c == b'\t' {
                self.pos += 1;
            } else {
                break;
            }
        }
    }

    #[inline]
    fn peek(&self) -> Option<u8> {
        self.b.get(self.pos).copied()
    }

    fn expect(&mut self, c: u8) -> JResult<()> {
        self.ws();
        if self.peek() == Some(c) {
            self.pos += 1;
            Ok(())
        } else {
            match self.peek() {
                Some(x) => self.err(format!("expected '{}', found '{}'", c as char, x as char)),
                None => self.err(format!("expected '{}', found end of message", c as char)),
            }
        }
    }

    /// Requires that only whitespace remains.
    pub(crate) fn end(&mut self) -> JResult<()> {
        self.ws();
        if self.pos == self.b.len() {
            Ok(())
        } else {
            self.err("unexpected text after the JSON object")
        }
    }

    /// Reads a string literal (the opening quote is next).
    fn string(&mut self) -> JResult<Cow<'a, str>> {
        self.expect(b'"')?;
        let start = self.pos;
        // Fast path: no escapes.
        let b = self.b;
        let mut i = start;
        while i < b.len() {
            let c = b[i];
            if c == b'"' {
                let text = self.slice(start, i)?;
                self.pos = i + 1;
                return Ok(Cow::Borrowed(text));
            }
            if c == b'\\' || c < 0x20 {
                break;
            }
            i += 1;
        }
        self.pos = i;
        match self.peek() {
            None => return self.err("unterminated string"),
            Some(c) if c < 0x20 => return self.err("control character in string"),
            _ => {}
        }
        let mut out: Vec<u8> = self.b[start..self.pos].to_vec();
        loop {
            let Some(c) = self.peek() else {
                return self.err("unterminated string");
            };
            self.pos += 1;
            match c {
                b'"' => break,
                b'\\' => {
                    let Some(e) = self.peek() else {
                        return self.err("unterminated escape");
                    };
                    self.pos += 1;
                    match e {
                        b'"' => out.push(b'"'),
                        b'\\' => out.push(b'\\'),
                        b'/' => out.push(b'/'),
                        b'b' => out.push(8),
                        b'f' => out.push(12),
                        b'n' => out.push(b'\n'),
                        b'r' => out.push(b'\r'),
                        b't' => out.push(b'\t'),
                        b'u' => {
                            let hi = self.hex4()?;
                            let code = if (0xD800..0xDC00).contains(&hi) {
                                if self.b.get(self.pos) != Some(&b'\\') || self.b.get(self.pos + 1) != Some(&b'u') {
                                    return self.err("unpaired surrogate in \\u escape");
                                }
                                self.pos += 2;
                                let lo = self.hex4()?;
                                if !(0xDC00..0xE000).contains(&lo) {
                                    return self.err("invalid low surrogate in \\u escape");
                                }
                                0x10000 + ((hi - 0xD800) << 10) + (lo - 0xDC00)
                            } else {
                                hi
                            };
                            match char::from_u32(code) {
                                Some(ch) => {
                                    let mut tmp = [0u8; 4];
                                    out.extend_from_slice(ch.encode_utf8(&mut tmp).as_bytes());
                                }
                                None => return self.err("invalid \\u escape"),
                            }
                        }
                        _ => return self.err("invalid escape in string"),
                    }
                }
                c if c < 0x20 => return self.err("control character in string"),
                c => out.push(c),
            }
        }
        match String::from_utf8(out) {
            Ok(s) => Ok(Cow::Owned(s)),
            Err(_) => self.err("string is not valid UTF-8"),
        }
    }

    fn hex4(&mut self) -> JResult<u32> {
        let Some(h) = self.b.get(self.pos..self.pos + 4) else {
            return self.err("truncated \\u escape");
        };
        let mut v = 0u32;
        for &c in h {
            let d = match c {
                b'0'..=b'9' => c - b'0',
                b'a'..=b'f' => c - b'a' + 10,
                b'A'..=b'F' => c - b'A' + 10,
                _ => return self.err("invalid hex digit in \\u escape"),
            };
            v = v * 16 + d as u32;
        }
        self.pos += 4;
        Ok(v)
    }

    /// Reads a number token (JSON grammar, strictly). Numbers of at most 15
    /// significant digits with a small exponent are computed exactly here (one
    /// correctly rounded operation on exact operands); the rest go to
    /// `str::parse::<f64>`, which is correctly rounded too.
    fn number(&mut self) -> JResult<(f64, &'a str, Option<u64>)> {
        let start = self.pos;
        let b = self.b;
        let n = b.len();
        let mut i = start;
        let neg = i < n && b[i] == b'-';
        if neg {
            i += 1;
        }
        // Integer part: "0" or [1-9][0-9]*.
        let int_start = i;
        if i < n && b[i] == b'0' {
            i += 1;
        } else if i < n && b[i].is_ascii_digit() {
            while i < n && b[i].is_ascii_digit() {
                i += 1;
            }
        } else {
            self.pos = i;
            return self.err("invalid number");
        }
        let int_end = i;
        let (mut frac_start, mut frac_end) = (i, i);
        if i < n && b[i] == b'.' {
            i += 1;
            frac_start = i;
            while i < n && b[i].is_ascii_digit() {
                i += 1;
            }
            frac_end = i;
            if frac_end == frac_start {
                self.pos = i;
                return self.err("invalid number: digit expected after '.'");
            }
        }
        let mut exp: i32 = 0;
        let has_exp = i < n && (b[i] == b'e' || b[i] == b'E');
        if has_exp {
            i += 1;
            let eneg = i < n && b[i] == b'-';
            if i < n && (b[i] == b'-' || b[i] == b'+') {
                i += 1;
            }
            let e_start = i;
            while i < n && b[i].is_ascii_digit() {
                exp = exp.saturating_mul(10).saturating_add((b[i] - b'0') as i32);
                i += 1;
            }
            if i == e_start {
                self.pos = i;
                return self.err("invalid number: digit expected in exponent");
            }
            if eneg {
                exp = -exp;
            }
        }
        let text = self.slice(start, i)?;
        self.pos = i;
        // Significant digits: the integer part without leading zeros, then the
        // fraction (its leading zeros count only when the integer part is zero).
        let int_digits = &b[int_start..int_end];
        let frac_digits = &b[frac_start..frac_end];
        let int_is_zero = int_digits == b"0";
        let frac_sig = if int_is_zero {
            let lz = frac_digits.iter().take_while(|&&c| c == b'0').count();
            &frac_digits[lz..]
        } else {
            frac_digits
        };
        let int_sig: &[u8] = if int_is_zero { &[] } else { int_digits };
        let sig = int_sig.len() + frac_sig.len();
        let int = if neg || has_exp || frac_end != frac_start {
            None
        } else if int_digits.len() <= 19 {
            Some(int_digits.iter().fold(0u64, |m, &c| m * 10 + (c - b'0') as u64))
        } else {
            text.parse::<u64>().ok()
        };
        if sig <= 15 {
            let mant = int_sig.iter().chain(frac_sig).fold(0u64, |m, &c| m * 10 + (c - b'0') as u64);
            let e10 = exp.saturating_sub(frac_digits.len() as i32);
            if (-22..=22).contains(&e10) {
                let m = mant as f64;
                let v = if e10 >= 0 { m * POW10[e10 as usize] } else { m / POW10[(-e10) as usize] };
                return Ok((if neg { -v } else { v }, text, int));
            }
        }
        match text.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok((v, text, int)),
            _ => {
                self.pos = start;
                self.err("number out of range (not a finite double)")
            }
        }
    }

    fn literal(&mut self, word: &'static str) -> JResult<()> {
        if self.b[self.pos..].starts_with(word.as_bytes()) {
            self.pos += word.len();
            Ok(())
        } else {
            self.err("invalid literal")
        }
    }

    /// Skips any value (used for nested values of the flat topics).
    fn skip_value(&mut self, depth: usize) -> JResult<()> {
        if depth > 64 {
            return self.err("nesting too deep");
        }
        self.ws();
        match self.peek() {
            Some(b'{') => {
                self.pos += 1;
                self.ws();
                if self.peek() == Some(b'}') {
                    self.pos += 1;
                    return Ok(());
                }
                loop {
                    self.ws();
                    self.string()?;
                    self.expect(b':')?;
                    self.skip_value(depth + 1)?;
                    self.ws();
                    match self.peek() {
                        Some(b',') => self.pos += 1,
                        Some(b'}') => {
                            self.pos += 1;
                            return Ok(());
                        }
                        _ => return self.err("expected ',' or '}' in object"),
                    }
                }
            }
            Some(b'[') => {
                self.pos += 1;
                self.ws();
                if self.peek() == Some(b']') {
                    self.pos += 1;
                    return Ok(());
                }
                loop {
                    self.skip_value(depth + 1)?;
                    self.ws();
                    match self.peek() {
                        Some(b',') => self.pos += 1,
                        Some(b']') => {
                            self.pos += 1;
                            return Ok(());
                        }
                        _ => return self.err("expected ',' or ']' in array"),
                    }
                }
            }
            _ => self.scalar().map(|_| ()),
        }
    }

    /// Reads one scalar value (or skips a nested one and reports [`Scalar::Nested`]).
    fn scalar(&mut self) -> JResult<Scalar<'a>> {
        self.ws();
        match self.peek() {
            Some(b'"') => Ok(Scalar::Str(self.string()?)),
            Some(b'-') if self.b.get(self.pos + 1) == Some(&b'I') => {
                self.pos += 1;
                self.literal("Infinity")?;
                Ok(Scalar::NonFinite("-Infinity"))
            }
            Some(b'-' | b'0'..=b'9') => {
                let (value, text, int) = self.number()?;
                Ok(Scalar::Num { value, text, int })
            }
            Some(b't') => self.literal("true").map(|_| Scalar::Bool(true)),
            Some(b'f') => self.literal("false").map(|_| Scalar::Bool(false)),
            Some(b'n') => self.literal("null").map(|_| Scalar::Null),
            Some(b'N') => self.literal("NaN").map(|_| Scalar::NonFinite("NaN")),
            Some(b'I') => self.literal("Infinity").map(|_| Scalar::NonFinite("Infinity")),
            Some(b'{' | b'[') => {
                self.skip_value(0)?;
                Ok(Scalar::Nested)
            }
            Some(c) => self.err(format!("unexpected character '{}'", c as char)),
            None => self.err("unexpected end of message"),
        }
    }

    /// Walks a flat object, calling `f(key, value)` for each member in order.
    pub(crate) fn flat_object<E: From<JsonError>>(
        &mut self,
        mut f: impl FnMut(&str, Scalar<'a>) -> Result<(), E>,
    ) -> Result<(), E> {
        self.utf8()?;
        self.expect(b'{')?;
        self.ws();
        if self.peek() == Some(b'}') {
            self.pos += 1;
            return Ok(self.end()?);
        }
        loop {
            self.ws();
            let key = self.string()?;
            self.expect(b':')?;
            let value = match self.scalar() {
                Ok(v) => v,
                Err(mut e) => {
                    e.field = Some(key.into_owned());
                    return Err(e.into());
                }
            };
            f(&key, value)?;
            self.ws();
            match self.peek() {
                Some(b',') => self.pos += 1,
                Some(b'}') => {
                    self.pos += 1;
                    return Ok(self.end()?);
                }
                Some(_) => return Ok(self.err("expected ',' or '}' after a value")?),
                None => return Ok(self.err("unexpected end of message")?),
            }
        }
    }

    /// Reads any value into a `serde_json::Value` (events: `data` is an object).
    pub(crate) fn value(&mut self, depth: usize) -> JResult<Value> {
        if depth > 64 {
            return self.err("nesting too deep");
        }
        self.ws();
        match self.peek() {
            Some(b'{') => {
                self.pos += 1;
                let mut map = Map::new();
                self.ws();
                if self.peek() == Some(b'}') {
                    self.pos += 1;
                    return Ok(Value::Object(map));
                }
                loop {
                    self.ws();
                    let key = self.string()?;
                    self.expect(b':')?;
                    let v = match self.value(depth + 1) {
                        Ok(v) => v,
                        Err(mut e) => {
                            if e.field.is_none() {
                                e.field = Some(key.to_string());
                            }
                            return Err(e);
                        }
                    };
                    map.insert(key.into_owned(), v);
                    self.ws();
                    match self.peek() {
                        Some(b',') => self.pos += 1,
                        Some(b'}') => {
                            self.pos += 1;
                            return Ok(Value::Object(map));
                        }
                        _ => return self.err("expected ',' or '}' in object"),
                    }
                }
            }
            Some(b'[') => {
                self.pos += 1;
                let mut arr = Vec::new();
                self.ws();
                if self.peek() == Some(b']') {
                    self.pos += 1;
                    return Ok(Value::Array(arr));
                }
                loop {
                    arr.push(self.value(depth + 1)?);
                    self.ws();
                    match self.peek() {
                        Some(b',') => self.pos += 1,
                        Some(b']') => {
                            self.pos += 1;
                            return Ok(Value::Array(arr));
                        }
                        _ => return self.err("expected ',' or ']' in array"),
                    }
                }
            }
            _ => {
                let at = self.pos;
                match self.scalar()? {
                    Scalar::Num { value, text, .. } => Ok(Value::Number(number_from(value, text))),
                    Scalar::Str(s) => Ok(Value::String(s.into_owned())),
                    Scalar::Bool(b) => Ok(Value::Bool(b)),
                    Scalar::Null => Ok(Value::Null),
                    Scalar::Nested => {
                        self.pos = at;
                        self.err("unexpected nested value")
                    }
                    Scalar::NonFinite(tok) => {
                        self.pos = at;
                        self.err(format!("non-finite number {tok}"))
                    }
                }
            }
        }
    }

    /// Collects the keys of the object at `path` (nested object keys), in document
    /// order; used to order sensor columns as the schema lists them.
    pub(crate) fn keys_at(&mut self, path: &[&str]) -> JResult<Vec<String>> {
        self.utf8()?;
        self.expect(b'{')?;
        let mut keys = Vec::new();
        self.ws();
        if self.peek() == Some(b'}') {
            self.pos += 1;
            return Ok(keys);
        }
        loop {
            self.ws();
            let key = self.string()?;
            self.expect(b':')?;
            self.ws();
            if path.is_empty() {
                keys.push(key.into_owned());
                self.skip_value(0)?;
            } else if *key == *path[0] && self.peek() == Some(b'{') {
                return self.keys_at(&path[1..]);
            } else {
                self.skip_value(0)?;
            }
            self.ws();
            match self.peek() {
                Some(b',') => self.pos += 1,
                Some(b'}') => {
                    self.pos += 1;
                    return Ok(keys);
                }
                _ => return self.err("expected ',' or '}' in object"),
            }
        }
    }
}

/// The `serde_json::Number` that serde_json itself would build from this token:
/// integers stay integers, everything else is a float.
fn number_from(value: f64, text: &str) -> Number {
    let integral = !text.bytes().any(|c| c == b'.' || c == b'e' || c == b'E');
    if integral {
        if let Ok(u) = text.parse::<u64>() {
            return Number::from(u);
        }
        if let Ok(i) = text.parse::<i64>() {
            return Number::from(i);
        }
    }
    // `value` is finite (checked by `number`), so this cannot fail.
    Number::from_f64(value).unwrap_or_else(|| Number::from(0))
}

/// Parses a whole JSON text into a `Value`.
pub(crate) fn parse_value(b: &[u8]) -> JResult<Value> {
    let mut p = Parser::new(b);
    p.utf8()?;
    let v = p.value(0)?;
    p.end()?;
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_round_trip_exactly() {
        let mut rng = 0x1234_5678_9abc_def0u64;
        for _ in 0..20000 {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            let v = f64::from_bits(rng);
            if !v.is_finite() {
                continue;
            }
            let mut out = Vec::new();
            push_f64(&mut out, v);
            let mut p = Parser::new(&out);
            let (back, _, _) = p.number().unwrap();
            assert_eq!(back.to_bits(), v.to_bits(), "{}", String::from_utf8_lossy(&out));
        }
    }

    #[test]
    fn fast_number_path_matches_std() {
        let cases = [
            "0",
            "-0",
            "1",
            "12.345",
            "0.001",
            "3599.999",
            "-2.5e-3",
            "1e22",
            "1e23",
            "123456789012345",
            "1234567890123456",
            "0.1",
            "7e-22",
            "9007199254740993",
            "1.7976931348623157e308",
            "5e-324",
            "0.000123",
            "100000000000000000000",
            "18446744073709551615",
            "18446744073709551616",
        ];
        for c in cases {
            let mut p = Parser::new(c.as_bytes());
            let (v, t, int) = p.number().unwrap();
            assert_eq!(t, c);
            assert_eq!(v.to_bits(), c.parse::<f64>().unwrap().to_bits(), "{c}");
            let want_int = if c.bytes().all(|b| b.is_ascii_digit()) { c.parse::<u64>().ok() } else { None };
            assert_eq!(int, want_int, "{c}");
        }
        let mut rng = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..20000 {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            let digits = rng % 1_000_000_000_000_000;
            let e = (rng >> 50) as i32 % 40 - 20;
            let c = format!("{digits}e{e}");
            let (v, _, _) = Parser::new(c.as_bytes()).number().unwrap();
            assert_eq!(v.to_bits(), c.parse::<f64>().unwrap().to_bits(), "{c}");
            let c = format!("{}.{:03}", digits % 100_000, rng % 1000);
            let (v, _, _) = Parser::new(c.as_bytes()).number().unwrap();
            assert_eq!(v.to_bits(), c.parse::<f64>().unwrap().to_bits(), "{c}");
        }
        assert!(Parser::new(b"\xff").flat_object(|_, _| Ok::<(), JsonError>(())).is_err());
    }

    #[test]
    fn flat_object_reports_nan_field() {
        let mut p = Parser::new(br#"{"seq": 1, "p_A": NaN}"#);
        let mut seen = Vec::new();
        p.flat_object(|k, v| {
            seen.push((k.to_string(), format!("{v:?}")));
            Ok::<(), JsonError>(())
        })
        .unwrap();
        assert!(seen[1].1.contains("NonFinite"));
    }

    #[test]
    fn strings_and_values() {
        let v = parse_value(br#"{"a":"x\u00e9\ud83d\ude00\n","b":[1,-2,3.5,true,null],"c":{}}"#).unwrap();
        assert_eq!(v["a"], "xé😀\n");
        assert_eq!(v["b"][1], -2);
        assert_eq!(v["b"][2], 3.5);
        let mut out = Vec::new();
        push_str(&mut out, "q\"\\\u{1}é");
        assert_eq!(parse_value(&out).unwrap(), "q\"\\\u{1}é");
        assert!(parse_value(b"{\"a\":1} x").is_err());
        assert!(parse_value(b"{\"a\":01}").is_err());
        assert!(parse_value(b"{\"a\":1e400}").is_err());
    }

    #[test]
    fn keys_in_order() {
        let mut p = Parser::new(br#"{"title":"x","properties":{"seq":{"type":"integer"},"z":{},"a":{}}}"#);
        assert_eq!(p.keys_at(&["properties"]).unwrap(), vec!["seq", "z", "a"]);
    }
}
