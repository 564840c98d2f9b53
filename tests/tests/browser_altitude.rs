//! An altitude simulation started from the altitude page: ADRC and PID overlaid on the
//! reference, and the metrics table filled.

use std::time::Duration;

use thrustlab_tests::browser_test;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_case1_simulation_of_both_controllers_runs_from_the_altitude_page() -> anyhow::Result<()>
{
    browser_test(async |browser, server| {
        browser.open(&server.url("/altitude")).await?;
        browser.select("#scenario", "case1").await?;
        browser.select("#controller", "both").await?;
        browser.click("#run-sim").await?;
        let points = browser
            .wait_chart("altitude-chart", Duration::from_secs(120))
            .await?;
        assert!(points > 100, "altitude chart points: {points}");
        let status = browser.text("#sim-status").await?;
        assert!(status.ends_with("done"), "status: {status}");

        let (t_ref, z_ref) = browser.chart_last("altitude-chart", "reference").await?;
        for ctrl in ["adrc", "pid"] {
            let (t, z) = browser.chart_last("altitude-chart", ctrl).await?;
            assert_eq!(t, t_ref, "{ctrl} covers the whole run");
            let tolerance = 0.05 * z_ref.abs().max(1.0);
            assert!(
                (z - z_ref).abs() < tolerance,
                "{ctrl}: final altitude {z} m against reference {z_ref} m"
            );
        }
        browser.wait_chart("thrust-chart", Duration::from_secs(1)).await?;

        // One numeric cell per controller for every metric.
        let cells = browser
            .client
            .execute(
                "return [...document.querySelectorAll('#sim-metrics td')].map(td => [td.dataset.controller, td.dataset.metric, td.textContent]);",
                vec![],
            )
            .await?;
        let cells = cells.as_array().cloned().unwrap_or_default();
        for metric in ["mean_abs_error_m", "rms_error_m", "max_abs_error_m"] {
            for ctrl in ["adrc", "pid"] {
                let cell = cells
                    .iter()
                    .find(|c| c[0] == ctrl && c[1] == metric)
                    .unwrap_or_else(|| panic!("no {metric} for {ctrl} in {cells:?}"));
                let v: f64 = cell[2].as_str().unwrap_or("").parse()?;
                assert!(v.is_finite() && v >= 0.0, "{ctrl} {metric} = {v}");
            }
        }
        // The metrics name their windows: case 1's stable stage and its ±0.5 m band.
        let labels = browser
            .client
            .execute(
                "const l = {}; for (const th of document.querySelectorAll('#sim-metrics th[data-metric]')) l[th.dataset.metric] = th.textContent; return l;",
                vec![],
            )
            .await?;
        let label = |m: &str| labels[m].as_str().unwrap_or("").to_owned();
        assert!(label("mean_abs_error_m").contains("140–200 s"), "{labels}");
        assert!(label("converge_time_s").contains("±0.5 m"), "{labels}");
        assert!(label("max_abs_error_m").contains("first disturbance (100 s)"), "{labels}");
        let windows = browser.text("#sim-windows").await?;
        assert!(windows.contains("stable stage 140–200 s") && windows.contains("±0.5 m band"), "{windows}");
        browser.screenshot("altitude-case1").await?;
        browser.screenshot_at("altitude-metrics", "#sim-metrics").await?;

        // A small Monte Carlo study adds the p5–p95 envelope and its summary.
        browser.fill("#mc-runs", "20").await?;
        browser.fill("#mc-seed", "7").await?;
        browser.click("#run-sim").await?;
        let envelope = browser
            .wait_chart("envelope-chart", Duration::from_secs(180))
            .await?;
        assert!(envelope > 100, "envelope medians plotted: {envelope}");
        let summary = browser.text("#mc-summary").await?;
        assert!(
            summary.contains("20 runs") && summary.contains("converged"),
            "Monte Carlo summary: {summary}"
        );
        browser
            .screenshot_at("altitude-monte-carlo", "#envelope-chart")
            .await?;
        assert!(browser.js_errors().await?.is_empty());
        anyhow::Ok(())
    })
    .await
}
