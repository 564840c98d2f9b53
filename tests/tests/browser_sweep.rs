//! Short sweeps of both propellers recorded from the sweep page on the virtual rig (choosing
//! the 21×10 mounts it), fitted side by side on the identify page (measured points against
//! the model curve and its band), and listed on the runs page.

use std::time::Duration;

use thrustlab_tests::browser_test;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sweeps_of_both_propellers_are_fitted_side_by_side_on_the_identify_page()
-> anyhow::Result<()> {
    browser_test(async |browser, server| {
        browser.open(&server.url("/sweep")).await?;
        browser.arm_via_dialog().await?;
        browser.start_short_sweep().await?;

        // Done: five step means (the live samples are replaced by them).
        browser
            .wait_js(
                "return document.querySelectorAll('#sweep-results tbody tr').length === 5;",
                Duration::from_secs(60),
            )
            .await?;
        let points = browser
            .wait_chart("sweep-chart", Duration::from_secs(2))
            .await?;
        assert_eq!(points, 5, "one plotted point per step");
        let progress = browser
            .client
            .execute("return document.getElementById('sweep-progress').value;", vec![])
            .await?;
        assert_eq!(progress.as_f64(), Some(1.0), "progress bar full");
        // Thrust grows with duty.
        let thrusts = browser
            .client
            .execute(
                "return window.__charts['sweep-chart'].points('mean thrust').map(p => p[1]);",
                vec![],
            )
            .await?;
        let thrusts: Vec<f64> = thrusts
            .as_array()
            .map(|a| a.iter().filter_map(serde_json::Value::as_f64).collect())
            .unwrap_or_default();
        assert!(
            thrusts.windows(2).all(|w| w[1] > w[0]),
            "thrust rises with duty: {thrusts:?}"
        );
        browser.screenshot("sweep-done").await?;

        // The 21×10: the page says the virtual rig mounts it; the same plan runs on it.
        let first_run = browser.text("#sweep-run-link").await?;
        browser.select("#prop", "21x10").await?;
        let note = browser.text("#mount-note").await?;
        assert!(note.contains("mounts the 21x10"), "mount note: {note}");
        browser.click("#start-sweep").await?;
        let first = serde_json::to_string(&first_run)?;
        browser
            .wait_js(
                &format!(
                    "const t = document.getElementById('sweep-run-link').textContent; \
                     return t.includes('run ') && t !== {first} && \
                     document.querySelectorAll('#sweep-results tbody tr').length === 5;"
                ),
                Duration::from_secs(60),
            )
            .await?;
        let rig = browser.api_get("/api/rig").await?;
        assert_eq!(rig["prop"], "21x10", "{rig}");

        browser.open(&server.url("/identify")).await?;
        browser
            .wait_js(
                "return document.querySelectorAll('#run-list input.run-pick').length === 2;",
                Duration::from_secs(5),
            )
            .await?;
        browser
            .client
            .execute(
                "document.querySelectorAll('#run-list input.run-pick').forEach(i => { if (!i.checked) i.click(); });",
                vec![],
            )
            .await?;
        browser.click("#fit").await?;
        for prop in ["15x8", "21x10"] {
            let n = browser
                .wait_chart(&format!("fit-chart-{prop}"), Duration::from_secs(20))
                .await?;
            assert!(n > 5, "{prop}: points and model curve plotted: {n}");
        }
        let rows = browser
            .client
            .execute(
                "return [...document.querySelectorAll('#param-table tbody tr')].map(r => r.textContent);",
                vec![],
            )
            .await?;
        let rows = rows.to_string();
        assert!(rows.contains("C_th"), "C_th row: {rows}");
        assert!(rows.contains("C_q"), "C_q row: {rows}");
        let href = browser.find("#download-params").await?.attr("href").await?;
        assert!(
            href.as_deref().is_some_and(|h| h.starts_with("/api/params/")),
            "download link {href:?}"
        );
        browser.screenshot("identify-fit").await?;

        browser.open(&server.url("/runs")).await?;
        browser
            .wait_js(
                "return [...document.querySelectorAll('#runs-table tbody tr')].some(r => r.textContent.includes('sweep'));",
                Duration::from_secs(5),
            )
            .await?;
        browser.screenshot("runs-with-sweep").await?;

        // Deleting asks first, then removes the run on the server.
        for left in [1, 0] {
            browser.click("#runs-table .delete-run").await?;
            browser
                .wait_for("#delete-dialog[open] #delete-confirm", Duration::from_secs(5))
                .await?
                .click()
                .await?;
            browser
                .wait_js(
                    &format!(
                        "return document.querySelectorAll('#runs-table .delete-run').length === {left};"
                    ),
                    Duration::from_secs(5),
                )
                .await?;
        }
        let runs = browser.api_get("/api/runs").await?;
        assert_eq!(runs, serde_json::json!([]), "the runs are gone");
        assert!(browser.js_errors().await?.is_empty());
        anyhow::Ok(())
    })
    .await
}
