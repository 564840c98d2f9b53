//! The static assets (`/static/{path}`), compiled into the binary with `include_bytes!`.

/// Every static asset: `(path under /static/, content type, bytes)`.
pub const ASSETS: &[(&str, &str, &[u8])] = &[
    ("style.css", CSS, include_bytes!("../static/style.css")),
    ("app.js", JS, include_bytes!("../static/app.js")),
    ("chart.js", JS, include_bytes!("../static/chart.js")),
    (
        "performance.js",
        JS,
        include_bytes!("../static/performance.js"),
    ),
    ("rig.js", JS, include_bytes!("../static/rig.js")),
    ("sweep.js", JS, include_bytes!("../static/sweep.js")),
    ("identify.js", JS, include_bytes!("../static/identify.js")),
    ("speed.js", JS, include_bytes!("../static/speed.js")),
    ("altitude.js", JS, include_bytes!("../static/altitude.js")),
    ("runs.js", JS, include_bytes!("../static/runs.js")),
    ("index.js", JS, include_bytes!("../static/index.js")),
    ("favicon.svg", SVG, include_bytes!("../static/favicon.svg")),
];

const CSS: &str = "text/css; charset=utf-8";
const JS: &str = "text/javascript; charset=utf-8";
const SVG: &str = "image/svg+xml";

/// The asset served at `/static/{path}`: its content type and bytes, or `None` when there
/// is no such asset (the server answers 404).
pub fn asset(path: &str) -> Option<(&'static str, &'static [u8])> {
    ASSETS
        .iter()
        .find(|(name, _, _)| *name == path)
        .map(|(_, content_type, bytes)| (*content_type, *bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_asset_is_found_with_a_content_type_matching_its_extension() {
        for (name, _, _) in ASSETS {
            let (content_type, bytes) = asset(name).expect("listed asset is served");
            assert!(!bytes.is_empty(), "{name} is empty");
            let expected = match name.rsplit('.').next() {
                Some("css") => "text/css",
                Some("js") => "text/javascript",
                Some("svg") => "image/svg+xml",
                other => panic!("unexpected extension {other:?} of {name}"),
            };
            assert!(content_type.starts_with(expected), "{name}: {content_type}");
        }
    }

    #[test]
    fn unknown_and_traversal_paths_are_not_served() {
        assert!(asset("nope.js").is_none());
        assert!(asset("../src/lib.rs").is_none());
        assert!(asset("").is_none());
    }

    #[test]
    fn scripts_do_not_load_anything_from_other_origins() {
        for (name, _, bytes) in ASSETS {
            let text = std::str::from_utf8(bytes).expect("assets are UTF-8");
            // The SVG namespace is a name, not a resource that is loaded.
            let text = text.replace("http://www.w3.org/2000/svg", "");
            assert!(!text.contains("http://"), "{name} references http://");
            assert!(!text.contains("https://"), "{name} references https://");
        }
    }
}
