//! The thrust unit a user chooses is remembered by the browser and converts every thrust
//! shown (the data stay in newtons); the Rig page's limits panel tightens the limits in
//! force, refuses to loosen them past the bench's own, and says which field was wrong.

use std::time::Duration;

use serde_json::json;
use thrustlab_tests::browser_test;

const N_PER_KGF: f64 = 9.80665;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_thrust_unit_is_remembered_and_converts_the_readouts() -> anyhow::Result<()> {
    browser_test(async |browser, server| {
        browser.open(&server.url("/rig")).await?;
        browser.select("#thrust-unit", "kgf").await?;
        browser.open(&server.url("/rig")).await?;
        let chosen = browser.find("#thrust-unit").await?.prop("value").await?;
        assert_eq!(
            chosen.as_deref(),
            Some("kgf"),
            "the choice survives a reload"
        );
        for css in [".readout .thrust-unit", ".statusbar .thrust-unit"] {
            assert_eq!(browser.text(css).await?, "kgf", "{css}");
        }
        let label = browser
            .client
            .execute(
                "return window.__charts['telemetry-chart'].opts.yLabel;",
                vec![],
            )
            .await?;
        assert_eq!(label, json!("thrust (kgf)"));

        // Spinning: the readout is the server's newtons in kgf.
        browser.arm_via_dialog().await?;
        browser.fill("#duty-input", "40").await?;
        browser.click("#set-duty").await?;
        browser
            .wait_js(
                "return Number(document.getElementById('speed-value').textContent) > 4000;",
                Duration::from_secs(10),
            )
            .await?;
        tokio::time::sleep(Duration::from_millis(500)).await;
        let rig = browser.api_get("/api/rig").await?;
        let shown: f64 = browser.text("#thrust-value").await?.parse()?;
        let newtons = rig["thrust_n"].as_f64().unwrap_or(f64::NAN);
        assert!(newtons > 5.0, "{rig}");
        assert!(
            (shown - newtons / N_PER_KGF).abs() < 0.03 * newtons / N_PER_KGF,
            "{shown} kgf shown for {newtons} N"
        );
        let (_, plotted) = browser.chart_last("telemetry-chart", "thrust").await?;
        assert!((plotted / shown - 1.0).abs() < 0.1, "plotted {plotted} kgf");
        browser.screenshot("rig-kgf").await?;

        // The same choice on the sweep page (its steps table is headed in kgf).
        browser.click("#zero-duty").await?;
        browser.click("#disarm").await?;
        browser.open(&server.url("/sweep")).await?;
        let label = browser
            .client
            .execute("return window.__charts['sweep-chart'].opts.yLabel;", vec![])
            .await?;
        assert_eq!(label, json!("thrust (kgf)"));
        assert!(browser.js_errors().await?.is_empty());
        anyhow::Ok(())
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_limits_panel_tightens_and_refuses_to_loosen() -> anyhow::Result<()> {
    browser_test(async |browser, server| {
        browser.open(&server.url("/rig")).await?;
        browser
            .wait_for("#limit-max_thrust_n", Duration::from_secs(5))
            .await?;
        let bench = browser.api_get("/api/rig").await?["limits"]["max_thrust_n"]
            .as_f64()
            .unwrap_or(f64::NAN);
        assert_eq!(bench, 65.0, "the 15×8 bench");

        browser.fill("#limit-max_thrust_n", "30").await?;
        browser.fill("#limit-max_speed_rpm", "8000").await?;
        browser.click("#apply-limits").await?;
        browser
            .wait_js(
                "return document.getElementById('limits-status').textContent.startsWith('Applied');",
                Duration::from_secs(5),
            )
            .await?;
        let rig = browser.api_get("/api/rig").await?;
        assert_eq!(rig["limits"]["max_thrust_n"], json!(30), "{rig}");
        assert_eq!(rig["limits"]["max_speed_rpm"], json!(8000), "{rig}");
        let shown = browser
            .text("#limits-table tr[data-field=max_thrust_n] .in-force")
            .await?;
        assert_eq!(shown, "30");

        // Loosening past the bench is refused, in words, next to the field.
        browser.fill("#limit-max_thrust_n", "100").await?;
        browser.click("#apply-limits").await?;
        browser
            .wait_js(
                "return document.getElementById('limit-max_thrust_n').classList.contains('field-error');",
                Duration::from_secs(5),
            )
            .await?;
        let banner = browser.text("#error-banner").await?;
        assert!(
            banner.contains("Thrust 100 N is above this bench's 65 N"),
            "{banner}"
        );
        assert!(!banner.contains("→"), "no request line in the words: {banner}");
        let rig = browser.api_get("/api/rig").await?;
        assert_eq!(rig["limits"]["max_thrust_n"], json!(30), "unchanged: {rig}");
        browser.screenshot_at("rig-limits", "#limits-table").await?;

        // Back to the bench's own.
        browser.click("#bench-limits").await?;
        browser
            .wait_js(
                "return document.getElementById('limits-status').textContent.startsWith('Back');",
                Duration::from_secs(5),
            )
            .await?;
        let rig = browser.api_get("/api/rig").await?;
        assert_eq!(rig["limits"]["max_thrust_n"], json!(65), "{rig}");
        assert!(browser.js_errors().await?.is_empty());
        anyhow::Ok(())
    })
    .await
}
