//! The runs page offers every file of a run, a sweep's rig files (in their `rig/` folder)
//! included, and its links download them.

use std::time::Duration;

use thrustlab_tests::browser_test;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_runs_page_links_a_sweeps_rig_files() -> anyhow::Result<()> {
    browser_test(async |browser, server| {
    // A stored sweep as the server leaves it: steps.csv, run.json and the rig folder.
    let storage = thrustlab::storage::Storage::open(server.data.path())?;
    let files = [
        "steps.csv",
        "run.json",
        "rig/raw.csv",
        "rig/summary.csv",
        "rig/run.json",
    ];
    let meta = thrustlab::storage::RunMeta {
        id: "sweep-1".into(),
        kind: thrustlab::jobs::JobKind::Sweep,
        created: thrustlab::storage::rfc3339_now(),
        label: "15x8 sweep, 0 steps".into(),
        prop: Some("15x8".into()),
        status: thrustlab::jobs::JobStatus::Done,
        files: files.iter().map(|f| (*f).to_owned()).collect(),
    };
    storage.save_run(
        &meta,
        &serde_json::json!({"steps": []}),
        &[("steps.csv".into(), b"duty\n".to_vec())],
    )?;
    let rig = server.data.path().join("runs").join("sweep-1").join("rig");
    std::fs::create_dir_all(&rig)?;
    for f in ["raw.csv", "summary.csv", "run.json"] {
        std::fs::write(rig.join(f), format!("the {f} of the rig\n"))?;
    }
        browser.open(&server.url("/runs")).await?;
        browser
            .wait_for("#run-sweep-1 a[download]", Duration::from_secs(5))
            .await?;
        let links = browser
            .client
            .execute(
                "return [...document.querySelectorAll('#run-sweep-1 a[download]')].map(a => [a.textContent, a.getAttribute('href')]);",
                vec![],
            )
            .await?;
        let links: Vec<(String, String)> = serde_json::from_value(links)?;
        let names: Vec<&str> = links.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, files, "every listed file is offered");
        for (name, href) in &links {
            assert_eq!(href, &format!("/api/runs/sweep-1/files/{name}"));
            if let Some(f) = name.strip_prefix("rig/") {
                let text = browser
                    .client
                    .execute_async(
                        "const [href, done] = arguments; fetch(href).then(r => r.text()).then(done, e => done(String(e)));",
                        vec![serde_json::json!(href)],
                    )
                    .await?;
                assert_eq!(text.as_str(), Some(format!("the {f} of the rig\n").as_str()));
            }
        }
        browser.screenshot("runs-rig-files").await?;
        assert!(browser.js_errors().await?.is_empty());
        anyhow::Ok(())
    })
    .await
}
