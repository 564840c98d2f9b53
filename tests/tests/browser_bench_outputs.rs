//! What a bench user takes away, from the pages: a sweep's steps with their power and
//! efficiency and the plots against speed and command, the exports for flight stacks and
//! simulators downloaded from the identify page (with the vehicle's hover values), the
//! identified parameters still shown after a reload, and a stored sweep's report and
//! re-plot from the runs page.

use std::time::Duration;

use serde_json::{Value, json};
use thrustlab_tests::browser_test;

/// `fetch(href)` from the page: status, `content-disposition` and body text.
async fn fetch(browser: &thrustlab_tests::Browser, href: &str) -> anyhow::Result<Value> {
    Ok(browser
        .client
        .execute_async(
            "const [href, done] = arguments; fetch(href).then(async r => done({status: r.status, disposition: r.headers.get('content-disposition'), text: await r.text()}), e => done({status: 0, text: String(e)}));",
            vec![json!(href)],
        )
        .await?)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sweep_gives_power_and_efficiency_exports_a_report_and_a_replot() -> anyhow::Result<()> {
    browser_test(async |browser, server| {
        browser.open(&server.url("/sweep")).await?;
        browser.arm_via_dialog().await?;
        browser.start_short_sweep().await?;
        browser
            .wait_js(
                "return document.querySelectorAll('#sweep-results tbody tr').length === 5 && \
                 document.getElementById('steps-note').textContent.includes('RCbenchmark');",
                Duration::from_secs(60),
            )
            .await?;

        // The steps table: power and efficiency per step, named with their units.
        let table = browser
            .client
            .execute(
                "const t = document.getElementById('sweep-results'); \
                 return {head: [...t.tHead.rows[0].cells].map(c => c.textContent), \
                         rows: [...t.tBodies[0].rows].map(r => [...r.cells].map(c => c.textContent))};",
                vec![],
            )
            .await?;
        let head: Vec<String> = serde_json::from_value(table["head"].clone())?;
        let rows: Vec<Vec<String>> = serde_json::from_value(table["rows"].clone())?;
        let col = |name: &str| {
            head.iter()
                .position(|h| h == name)
                .unwrap_or_else(|| panic!("no column `{name}` in {head:?}"))
        };
        let top = rows.last().expect("five rows");
        let value = |name: &str| -> f64 { top[col(name)].parse().unwrap_or(f64::NAN) };
        let (pe, pm) = (value("electrical power (W)"), value("mechanical power (W)"));
        assert!(pe > 50.0 && pm > 0.5 * pe && pm < pe, "{pe} W electrical, {pm} W mechanical");
        let eta = value("motor efficiency (%)");
        assert!((100.0 * pm / pe - eta).abs() < 0.2, "η {eta} % from {pm}/{pe}");
        let (gf_w, n_w) = (value("overall efficiency (gf/W)"), value("overall efficiency (N/W)"));
        assert!(gf_w > 2.0 && gf_w < 20.0, "{gf_w} gf/W");
        assert!((gf_w * 9.80665e-3 / n_w - 1.0).abs() < 0.01, "{gf_w} gf/W against {n_w} N/W");
        let thrust: f64 = top[col("thrust (N)")].parse()?;
        assert!((thrust / pe / n_w - 1.0).abs() < 0.01, "N/W = thrust / electrical power");
        for name in ["battery current (A)", "motor current (A)"] {
            assert!(value(name) > 0.0, "{name}: {top:?}");
        }

        // Thrust, power and efficiency against speed, then against command.
        for id in ["sweep-perf-thrust", "sweep-perf-power", "sweep-perf-efficiency", "sweep-perf-motor-efficiency"] {
            let n = browser.wait_chart(id, Duration::from_secs(5)).await?;
            assert!(n >= 5, "#{id}: {n} points");
        }
        browser.select("#sweep-perf-x", "command").await?;
        let (u, _) = browser.chart_last("sweep-perf-thrust", "model").await?;
        assert_eq!(u, 100.0, "the throttle curve spans the command range");
        browser.screenshot_at("sweep-performance", "#sweep-perf-thrust").await?;

        // Identify, then download each export with the vehicle's hover values.
        browser.open(&server.url("/identify")).await?;
        browser
            .wait_for("#run-list input.run-pick", Duration::from_secs(5))
            .await?;
        browser.click("#fit").await?;
        browser.wait_chart("fit-chart-15x8", Duration::from_secs(20)).await?;
        browser.fill("#mass_kg", "2").await?;
        browser.fill("#rotors", "4").await?;
        browser
            .wait_js(
                "const a = document.querySelectorAll('a.export-link[href*=\"mass_kg=2\"]'); return a.length === 5;",
                Duration::from_secs(20),
            )
            .await?;
        for (format, ext, key) in [
            ("px4", "params", "THR_MDL_FAC"),
            ("ardupilot", "param", "MOT_THST_HOVER"),
            ("gazebo", "sdf", "motorConstant"),
            ("rotorpy", "py", "k_eta"),
            ("pybullet", "urdf", "kf"),
        ] {
            let link = browser
                .find(&format!("a.export-link[data-format=\"{format}\"][data-prop=\"15x8\"]"))
                .await?;
            let href = link.attr("href").await?.unwrap_or_default();
            assert!(href.contains(&format!("format={format}")), "{href}");
            let download = link.attr("download").await?.unwrap_or_default();
            assert_eq!(download, format!("15x8.{ext}"));
            let got = fetch(browser, &href).await?;
            assert_eq!(got["status"], 200, "{format}: {got}");
            assert_eq!(
                got["disposition"].as_str(),
                Some(format!("attachment; filename=\"15x8.{ext}\"").as_str()),
                "{format}"
            );
            let text = got["text"].as_str().unwrap_or("");
            assert!(text.contains(key), "{format} has {key}: {text}");
            assert!(!text.contains(&server.data.path().display().to_string()), "the data folder is not shown");
        }
        browser
            .screenshot_at("identify-exports", "#exports")
            .await?;
        browser.screenshot_at("identify-parameters", "#param-table").await?;

        // After a reload the current parameters, the exports and the vehicle are still there.
        browser.open(&server.url("/identify")).await?;
        browser
            .wait_js(
                "return document.getElementById('params-note').textContent.startsWith('Current parameters') && \
                 document.querySelectorAll('a.export-link[href*=\"rotors=4\"]').length === 5;",
                Duration::from_secs(10),
            )
            .await?;
        let rows = browser
            .client
            .execute(
                "return [...document.querySelectorAll('#param-table tbody tr, #motor-table tbody tr')].map(r => r.textContent).join(' | ');",
                vec![],
            )
            .await?;
        let rows = rows.as_str().unwrap_or("");
        for label in ["thrust coefficientC_th", "N/(r/min)²", "armature resistanceR_a", "back-EMF constantK_e"] {
            assert!(rows.contains(label), "`{label}` in {rows}");
        }
        for internal in ["k_q_nm_per_rad_s2", "fit.r2", "r2_centred"] {
            assert!(!rows.contains(internal), "`{internal}` in {rows}");
        }

        // The runs page: the sweep's report (a page of its own with its figures) and a re-plot.
        browser.open(&server.url("/runs")).await?;
        let report = browser
            .wait_for("#runs-table a.report-link", Duration::from_secs(5))
            .await?;
        let href = report.attr("href").await?.unwrap_or_default();
        assert!(href.ends_with("/report"), "{href}");
        browser.click("#runs-table .replot-run").await?;
        for id in ["replot-perf-thrust", "replot-perf-efficiency"] {
            let n = browser.wait_chart(id, Duration::from_secs(10)).await?;
            assert!(n >= 5, "#{id}: {n}");
        }
        let rows = browser
            .client
            .execute("return document.querySelectorAll('#replot-steps tbody tr').length;", vec![])
            .await?;
        assert_eq!(rows, json!(5));
        browser.screenshot_at("runs-replot", "#replot-perf-thrust").await?;
        assert!(browser.js_errors().await?.is_empty(), "{:?}", browser.js_errors().await?);

        browser.client.goto(&server.url(&href)).await?;
        let svgs = browser
            .client
            .execute("return document.querySelectorAll('svg').length;", vec![])
            .await?;
        assert!(svgs.as_u64().is_some_and(|n| n >= 3), "{svgs} SVG figures in the report");
        browser.screenshot("run-report").await?;
        anyhow::Ok(())
    })
    .await
}
