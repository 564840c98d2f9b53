//! Driving the virtual rig from the dashboard: the e-stop (button, Esc and Space) and
//! speed-loop step tests started from the speed page.

use std::time::Duration;

use serde_json::json;
use thrustlab_tests::browser_test;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn estop_button_esc_and_space_stop_the_motor_and_latch_a_cutoff() -> anyhow::Result<()> {
    browser_test(async |browser, server| {
        browser.open(&server.url("/rig")).await?;
        browser.arm_via_dialog().await?;
        browser.fill("#duty-input", "30").await?;
        browser.click("#set-duty").await?;
        browser
            .wait_js(
                "return Number(document.getElementById('speed-value').textContent) > 500;",
                Duration::from_secs(10),
            )
            .await?;

        browser.click("#estop").await?;
        browser
            .wait_status("CUT OFF", Duration::from_secs(5))
            .await?;
        let rig = browser.api_get("/api/rig").await?;
        assert_eq!(rig["duty"].as_f64(), Some(0.0), "{rig}");
        assert_eq!(rig["armed"], json!(false), "{rig}");
        assert!(rig["cutoff"].is_object(), "cutoff latched: {rig}");
        let banner_hidden = browser.find("#cutoff-banner").await?.attr("hidden").await?;
        assert!(banner_hidden.is_none(), "the cut-off banner is shown");
        browser.screenshot("rig-cut-off").await?;

        // Clearing leaves it disarmed; Esc latches the cutoff again.
        browser.click("#clear").await?;
        browser
            .wait_status("disarmed", Duration::from_secs(5))
            .await?;
        browser.press('\u{e00c}').await?;
        browser
            .wait_status("CUT OFF", Duration::from_secs(5))
            .await?;
        let rig = browser.api_get("/api/rig").await?;
        assert!(rig["cutoff"].is_object(), "Esc latched a cutoff: {rig}");

        // So does Space outside a text field.
        browser.click("#clear").await?;
        browser
            .wait_status("disarmed", Duration::from_secs(5))
            .await?;
        browser.press(' ').await?;
        browser
            .wait_status("CUT OFF", Duration::from_secs(5))
            .await?;
        assert!(browser.js_errors().await?.is_empty());
        anyhow::Ok(())
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_speed_step_test_runs_from_the_speed_page() -> anyhow::Result<()> {
    browser_test(async |browser, server| {
        browser.open(&server.url("/speed")).await?;
        browser.arm_via_dialog().await?;
        browser.select("#controller-kind", "adrc").await?;
        browser.fill("#omega_o", "150").await?;
        browser.fill("#omega_c", "30").await?;
        browser.fill("#from_rpm", "2000").await?;
        browser.fill("#to_rpm", "4000").await?;
        browser.fill("#hold_s", "2").await?;
        browser.click("#run-step").await?;

        let points = browser
            .wait_chart("speed-chart", Duration::from_secs(60))
            .await?;
        assert!(points > 100, "speed chart points: {points}");
        let (_, reference) = browser.chart_last("speed-chart", "reference").await?;
        assert_eq!(reference, 4000.0);
        let (t_end, speed) = browser.chart_last("speed-chart", "speed").await?;
        assert!(t_end > 2.0, "the plot covers the hold: {t_end} s");
        assert!(
            (speed - 4000.0).abs() < 0.03 * 4000.0,
            "final plotted speed {speed} r/min, target 4000"
        );
        for id in ["#rise-time", "#settling-time", "#overshoot", "#iae"] {
            let v: f64 = browser
                .text(id)
                .await?
                .parse()
                .map_err(|e| anyhow::anyhow!("{id} is not a number: {e}"))?;
            assert!(v.is_finite() && v >= 0.0, "{id} = {v}");
        }
        let rise: f64 = browser.text("#rise-time").await?.parse()?;
        assert!(rise > 0.0 && rise < 2.0, "rise time {rise} s");
        browser.wait_chart("disturbance-chart", Duration::from_secs(1)).await?;
        browser.screenshot("speed-step").await?;

        // A second test (PID) lists both; ticking the first overlays it on the speed plot.
        browser.select("#controller-kind", "pid").await?;
        browser.click("#run-step").await?;
        browser
            .wait_js(
                "return document.querySelectorAll('#history tbody tr').length === 2 && !document.getElementById('run-step').disabled;",
                Duration::from_secs(60),
            )
            .await?;
        browser
            .click("#history tbody tr:last-child input[type=checkbox]")
            .await?;
        let overlaid = browser
            .client
            .execute(
                "const c = window.__charts['speed-chart']; return c.has('test 1') && c.points('test 1').length > 100;",
                vec![],
            )
            .await?;
        assert_eq!(overlaid, json!(true), "test #1 overlaid on test #2");

        // A reload rebuilds the tests from the server's runs: the overlay and the form stay.
        browser.fill("#pre_s", "0.5").await?;
        browser.open(&server.url("/speed")).await?;
        browser
            .wait_js(
                "const c = window.__charts['speed-chart']; return document.querySelectorAll('#history tbody tr').length === 2 && \
                 c.has('test 1') && c.points('test 1').length > 100 && c.has('speed');",
                Duration::from_secs(10),
            )
            .await?;
        let ticked = browser
            .find("#history tbody tr:last-child input[type=checkbox]")
            .await?
            .prop("checked")
            .await?;
        assert_eq!(ticked.as_deref(), Some("true"), "the overlay is still ticked");
        let pre = browser.find("#pre_s").await?.prop("value").await?;
        assert_eq!(pre.as_deref(), Some("0.5"), "the form survives a reload");
        let kind = browser.find("#controller-kind").await?.prop("value").await?;
        assert_eq!(kind.as_deref(), Some("pid"));
        browser.screenshot("speed-after-reload").await?;
        browser.select("#controller-kind", "adrc").await?;

        // The gains go to the altitude page.
        browser.click("#send-to-altitude").await?;
        browser
            .wait_js(
                "return location.pathname === '/altitude' && document.getElementById('use-speed-loop').checked;",
                Duration::from_secs(10),
            )
            .await?;
        let omega_o = browser.find("#sl-omega_o").await?.prop("value").await?;
        assert_eq!(omega_o.as_deref(), Some("150"));
        assert!(browser.js_errors().await?.is_empty());

        // The runs page plots a stored speed test again: its step response.
        browser.open(&server.url("/runs")).await?;
        browser.select("#kind-filter", "speed_test").await?;
        browser.wait_for("#runs-table .replot-run", Duration::from_secs(5)).await?;
        browser.click("#runs-table .replot-run").await?;
        let n = browser
            .wait_chart("replot-speed-chart", Duration::from_secs(10))
            .await?;
        assert!(n > 200, "speed and reference re-plotted: {n}");
        browser.screenshot_at("runs-replot-speed", "#replot-speed-chart").await?;
        assert!(browser.js_errors().await?.is_empty());
        anyhow::Ok(())
    })
    .await
}
