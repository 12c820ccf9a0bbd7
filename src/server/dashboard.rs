//! The dashboard: one HTML page, served at `GET /` and `GET /dashboard`, that opens a session
//! and draws its track, clock, conditioning, uniqueness, DOPs, innovations, sky plot and
//! residuals live over the session's WebSocket — and the same page as a self-contained
//! offline report of a whole run ([`ReportWriter`], `riccati-pnt report`).
//!
//! The page's assets are files beside this one (`dashboard/index.html`, `dashboard/app.js`,
//! `dashboard/style.css`), embedded at build time and inlined into one document: no CDN, no
//! framework, no request besides the service's own API. A report is that document with the
//! session object and the fixes in a `<script type="application/json">` element, which the
//! page renders instead of connecting.

use std::io::{self, Write};
use std::sync::LazyLock;

use axum::http::{HeaderValue, header};
use axum::response::{Html, IntoResponse, Response};

use crate::wire::{Fix, SessionConfig};

const INDEX: &str = include_str!("dashboard/index.html");
const APP: &str = include_str!("dashboard/app.js");
const STYLE: &str = include_str!("dashboard/style.css");
/// Where a report's data goes; the live page keeps `null` there.
const DATA_SLOT: &str = r#"<script type="application/json" id="riccati-report">null</script>"#;
const DATA_OPEN: &str = r#"<script type="application/json" id="riccati-report">"#;

/// What the page may load: nothing but itself and the service's own API (and the WebSocket on
/// the same host). Scripts and styles are inline; nothing is fetched from anywhere else.
const CONTENT_SECURITY_POLICY: &str = "default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; \
     connect-src 'self'; img-src data:; base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

/// The document split around the data slot: (before, after).
static PARTS: LazyLock<(String, String)> = LazyLock::new(|| {
    // The slot first, so nothing in the inlined assets can be mistaken for it.
    let (before, after) = INDEX.split_once(DATA_SLOT).expect("index.html has the report data slot");
    let inline = |text: &str| text.replacen("/*STYLE*/", STYLE, 1).replacen("/*APP*/", APP, 1);
    (inline(before), inline(after))
});

/// The live page.
static LIVE: LazyLock<String> = LazyLock::new(|| format!("{}{DATA_SLOT}{}", PARTS.0, PARTS.1));

/// The live page as served: HTML with a policy that lets it reach nothing but this service.
pub fn page() -> Response {
    let mut response = Html(LIVE.as_str()).into_response();
    let headers = response.headers_mut();
    headers.insert(header::CONTENT_SECURITY_POLICY, HeaderValue::from_static(CONTENT_SECURITY_POLICY));
    headers.insert(header::REFERRER_POLICY, HeaderValue::from_static("no-referrer"));
    headers.insert(header::X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff"));
    headers.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    response
}

/// The live page's HTML (tests, and whoever embeds the service).
pub fn live_html() -> &'static str {
    LIVE.as_str()
}

/// Writes an offline report fix by fix, so a day of fixes never sits in memory: the page,
/// then the data (`{"title", "generator", "source", "config", "fixes": [...], "refusal"}`, every
/// `<` escaped so no string can close the script element), then the rest of the page.
pub struct ReportWriter<W: Write> {
    out: W,
    fixes: usize,
}

impl<W: Write> ReportWriter<W> {
    /// Start a report titled `title` of a run over `source` with the session `config`.
    pub fn start(mut out: W, title: &str, source: &str, config: &SessionConfig) -> io::Result<Self> {
        out.write_all(PARTS.0.as_bytes())?;
        out.write_all(DATA_OPEN.as_bytes())?;
        let generator = concat!("riccati-pnt ", env!("CARGO_PKG_VERSION"));
        write!(
            out,
            "{{\"title\":{},\"generator\":{},\"source\":{},\"config\":{},\"fixes\":[",
            json(&title)?,
            json(&generator)?,
            json(&source)?,
            json(config)?
        )?;
        Ok(Self { out, fixes: 0 })
    }

    /// One more fix (its NMEA sentences are left out: the page does not show them).
    pub fn push(&mut self, fix: &Fix) -> io::Result<()> {
        if self.fixes > 0 {
            self.out.write_all(b",")?;
        }
        let text = if fix.nmea.is_some() { json(&Fix { nmea: None, ..fix.clone() })? } else { json(fix)? };
        self.out.write_all(text.as_bytes())?;
        self.fixes += 1;
        Ok(())
    }

    /// Fixes written so far.
    pub fn fixes(&self) -> usize {
        self.fixes
    }

    /// Close the data (with why the run stopped early, if it did) and the page.
    pub fn finish(mut self, refusal: Option<&str>) -> io::Result<W> {
        write!(self.out, "],\"refusal\":{}}}</script>", json(&refusal)?)?;
        self.out.write_all(PARTS.1.as_bytes())?;
        self.out.flush()?;
        Ok(self.out)
    }
}

/// JSON text safe inside a `<script>` element: `<` only occurs in strings, where `\u003c`
/// means the same.
fn json<T: serde::Serialize + ?Sized>(value: &T) -> io::Result<String> {
    let text = serde_json::to_string(value).map_err(io::Error::other)?;
    Ok(text.replace('<', "\\u003c"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_is_one_self_contained_document() {
        let page = live_html();
        assert!(page.contains(APP) && page.contains(STYLE));
        assert!(!page.contains("/*APP*/") && !page.contains("/*STYLE*/"));
        assert_eq!(page.matches("</script>").count(), 2, "the data and the app, nothing else closes a script");
        for forbidden in ["http://", "https://", "src=", "@import"] {
            assert!(!page.contains(forbidden), "the page loads nothing from elsewhere: {forbidden}");
        }
        // `url(...)` only for fragments of the document itself (clip paths).
        assert!(page.match_indices("url(").all(|(i, _)| page[i + 4..].starts_with('#')));
    }

    #[test]
    fn report_data_cannot_close_its_script_element() {
        let config: SessionConfig = crate::wire::decode(r#"{"model": "clock_bias", "dimension": 2}"#).unwrap();
        let writer = ReportWriter::start(Vec::new(), "</script><b>x", "a.jsonl", &config).unwrap();
        let bytes = writer.finish(Some("line 3: </script>")).unwrap();
        let text = String::from_utf8(bytes).unwrap();
        assert_eq!(text.matches("</script>").count(), 2);
        assert!(text.contains("\\u003c/script>\\u003cb>x"));
    }
}
