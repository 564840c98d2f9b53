//! The HTML pages: one askama template per page, all extending `templates/base.html`
//! (navigation, the always-visible e-stop button, the rig status bar and the arm dialog).

use askama::Template;

/// Names of the pages [`render_page`] knows, in navigation order. `index` is served at `/`,
/// every other page at `/{name}`.
pub const PAGES: [&str; 7] = [
    "index", "rig", "sweep", "identify", "speed", "altitude", "runs",
];

/// What the server knows up front and puts into every page.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct PageContext {
    /// The server's version (shown in the footer), e.g. `0.1.0`.
    pub version: String,
    /// Which rig the server drives: `virtual` or the serial address.
    pub rig_label: String,
}

/// The `<title>` text of a page, or `None` for an unknown page name.
pub fn page_title(name: &str) -> Option<&'static str> {
    Some(match name {
        "index" => "Overview",
        "rig" => "Rig",
        "sweep" => "Sweep",
        "identify" => "Identify",
        "speed" => "Speed loop",
        "altitude" => "Altitude",
        "runs" => "Runs",
        _ => return None,
    })
}

/// Fields every page template has (the base layout uses them).
struct Common<'a> {
    ctx: &'a PageContext,
    /// The page's name, used to mark the current navigation link and load `/static/{page}.js`.
    page: &'static str,
    title: &'static str,
}

macro_rules! page_template {
    ($name:ident, $path:literal) => {
        #[derive(Template)]
        #[template(path = $path)]
        struct $name<'a> {
            c: Common<'a>,
        }
    };
}

page_template!(IndexPage, "index.html");
page_template!(RigPage, "rig.html");
page_template!(SweepPage, "sweep.html");
page_template!(IdentifyPage, "identify.html");
page_template!(SpeedPage, "speed.html");
page_template!(AltitudePage, "altitude.html");
page_template!(RunsPage, "runs.html");

/// Renders the page `name` (one of [`PAGES`]) to HTML; `None` when there is no such page.
pub fn render_page(name: &str, ctx: &PageContext) -> Option<Result<String, crate::Error>> {
    let page: &'static str = PAGES.iter().copied().find(|p| *p == name)?;
    let title = page_title(page)?;
    let c = Common { ctx, page, title };
    let rendered = match page {
        "index" => IndexPage { c }.render(),
        "rig" => RigPage { c }.render(),
        "sweep" => SweepPage { c }.render(),
        "identify" => IdentifyPage { c }.render(),
        "speed" => SpeedPage { c }.render(),
        "altitude" => AltitudePage { c }.render(),
        "runs" => RunsPage { c }.render(),
        _ => return None,
    };
    Some(rendered.map_err(|source| crate::Error::Render { page, source }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ctx() -> PageContext {
        PageContext {
            version: "0.1.0".into(),
            rig_label: "virtual <&>".into(),
        }
    }

    fn render(name: &str) -> String {
        render_page(name, &ctx())
            .expect("known page")
            .expect("renders")
    }

    #[test]
    fn every_page_renders_with_the_shared_layout() {
        for name in PAGES {
            let html = render(name);
            let title = page_title(name).expect("title");
            assert!(html.starts_with("<!doctype html>"), "{name}");
            assert!(
                html.contains(&format!("<title>{title} · thrustlab</title>")),
                "{name}"
            );
            assert!(html.contains(r#"id="estop""#), "{name} lacks the e-stop");
            for target in [
                "/rig",
                "/sweep",
                "/identify",
                "/speed",
                "/altitude",
                "/runs",
            ] {
                assert!(
                    html.contains(&format!(r#"href="{target}""#)),
                    "{name} lacks {target}"
                );
            }
            assert!(
                html.contains(&format!(r#"src="/static/{name}.js""#)),
                "{name} script"
            );
            assert!(html.contains("0.1.0"), "{name} shows the version");
        }
    }

    #[test]
    fn every_script_and_stylesheet_a_page_loads_is_served() {
        for name in PAGES {
            let html = render(name);
            for part in html.split("\"/static/").skip(1) {
                let path = part.split('"').next().unwrap_or_default();
                assert!(
                    crate::asset(path).is_some(),
                    "{name} loads missing /static/{path}"
                );
            }
        }
    }

    #[test]
    fn the_rig_label_is_html_escaped() {
        let html = render("rig");
        assert!(html.contains("virtual &#60;&#38;&#62;") || html.contains("virtual &lt;&amp;&gt;"));
        assert!(!html.contains("virtual <&>"));
    }

    #[test]
    fn unknown_pages_are_none() {
        assert!(render_page("admin", &ctx()).is_none());
        assert!(render_page("", &ctx()).is_none());
        assert!(page_title("admin").is_none());
    }

    #[test]
    fn the_current_page_is_marked_in_the_navigation() {
        let html = render("speed");
        assert!(html.contains(r#"<a href="/speed" aria-current="page""#));
        assert!(!html.contains(r#"<a href="/rig" aria-current="page""#));
    }

    /// The ids the browser tests and the contract (docs/api.md) rely on.
    #[test]
    fn pages_carry_the_contract_element_ids() {
        let expect = [
            (
                "rig",
                &[
                    "arm",
                    "arm-confirm",
                    "disarm",
                    "clear",
                    "rig-status",
                    "telemetry-chart",
                    "thrust-value",
                ][..],
            ),
            (
                "speed",
                &[
                    "omega_o",
                    "omega_c",
                    "b0",
                    "order",
                    "from_rpm",
                    "to_rpm",
                    "run-step",
                    "speed-chart",
                    "metrics",
                    "rise-time",
                    "settling-time",
                    "overshoot",
                    "iae",
                    "send-to-altitude",
                ][..],
            ),
            (
                "altitude",
                &[
                    "scenario",
                    "controller",
                    "run-sim",
                    "sim-status",
                    "altitude-chart",
                    "sim-metrics",
                ][..],
            ),
            (
                "sweep",
                &["prop", "start-sweep", "sweep-progress", "sweep-chart"][..],
            ),
            (
                "identify",
                &[
                    "run-list",
                    "fit",
                    "fit-charts",
                    "param-table",
                    "download-params",
                ][..],
            ),
            ("runs", &["runs-table"][..]),
        ];
        for (page, ids) in expect {
            let html = render(page);
            for id in ids {
                let needle = format!(r#"id="{id}""#);
                assert_eq!(
                    html.matches(&needle).count(),
                    1,
                    "{page}: #{id} exactly once"
                );
            }
        }
    }
}
