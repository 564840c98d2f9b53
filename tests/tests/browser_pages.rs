//! Every dashboard page loads in a real browser against the real server: the right title,
//! the navigation and the e-stop are there, and no script error was raised. Screenshots of
//! each page land in `target/screenshots/`.

use std::time::Duration;

use thrustlab_tests::browser_test;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_page_loads_without_script_errors() -> anyhow::Result<()> {
    browser_test(async |browser, server| {
        for page in web::PAGES {
            let path = if page == "index" {
                "/".to_owned()
            } else {
                format!("/{page}")
            };
            browser.open(&server.url(&path)).await?;
            let title = web::page_title(page).expect("every page has a title");
            assert_eq!(
                browser.client.title().await?,
                format!("{title} · thrustlab")
            );
            for target in [
                "/rig",
                "/sweep",
                "/identify",
                "/speed",
                "/altitude",
                "/runs",
            ] {
                browser.find(&format!("nav a[href=\"{target}\"]")).await?;
            }
            let estop = browser.find("#estop").await?;
            assert!(estop.is_displayed().await?, "{path}: the e-stop is visible");
            let status = browser.text("#rig-status").await?;
            assert!(
                ["armed", "disarmed", "CUT OFF"].contains(&status.as_str()),
                "{path}: rig status `{status}`"
            );
            // Give late fetches (run lists, health) time to fail loudly if they are going to.
            tokio::time::sleep(Duration::from_millis(500)).await;
            let errors = browser.js_errors().await?;
            assert!(errors.is_empty(), "{path}: script errors {errors:?}");
            let banner_hidden = browser
                .client
                .execute(
                    "return document.getElementById('error-banner').hidden;",
                    vec![],
                )
                .await?;
            assert_eq!(
                banner_hidden,
                serde_json::Value::Bool(true),
                "{path}: error banner shown: {}",
                browser.text("#error-banner").await.unwrap_or_default()
            );
            browser.screenshot(page).await?;
        }
        anyhow::Ok(())
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_rig_page_plots_live_telemetry() -> anyhow::Result<()> {
    browser_test(async |browser, server| {
        browser.open(&server.url("/rig")).await?;
        let first = browser
            .wait_chart("telemetry-chart", Duration::from_secs(10))
            .await?;
        tokio::time::sleep(Duration::from_secs(1)).await;
        let later = browser
            .wait_chart("telemetry-chart", Duration::from_secs(1))
            .await?;
        // ≥ 20 Hz: a second adds at least 20 samples (the window holds 10 s).
        assert!(
            later >= first + 20,
            "telemetry points {first} → {later} in 1 s"
        );
        for id in [
            "speed-live-chart",
            "current-live-chart",
            "voltage-live-chart",
        ] {
            browser.wait_chart(id, Duration::from_secs(2)).await?;
        }
        let thrust: f64 = browser.text("#thrust-value").await?.parse()?;
        assert!(thrust.is_finite());
        assert!(browser.js_errors().await?.is_empty());
        anyhow::Ok(())
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pages_fit_a_phone_width_without_sideways_scrolling() -> anyhow::Result<()> {
    browser_test(async |browser, server| {
        browser.client.set_window_size(420, 900).await?;
        for page in ["rig", "sweep", "speed", "altitude"] {
            browser.open(&server.url(&format!("/{page}"))).await?;
            let overflow = browser
                .client
                .execute(
                    "return document.documentElement.scrollWidth - document.documentElement.clientWidth;",
                    vec![],
                )
                .await?;
            assert!(
                overflow.as_f64().is_some_and(|px| px <= 1.0),
                "/{page} scrolls sideways by {overflow} px at 420 px"
            );
            assert!(browser.find("#estop").await?.is_displayed().await?);
            browser.screenshot(&format!("{page}-narrow")).await?;
        }
        anyhow::Ok(())
    })
    .await
}
