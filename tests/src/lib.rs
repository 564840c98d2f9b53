//! Shared harness of the end-to-end tests in `tests/tests/`.
//!
//! * [`TestServer`]: the real thrustlab server (`thrustlab::app`) in-process on a free
//!   loopback port, with the built-in virtual rig and a temporary data directory.
//! * [`Browser`]: `chromedriver` as a child process on a free loopback port and a fresh
//!   headless Chromium profile, driven over WebDriver with fantoccini.
//!
//! Where Chromium or chromedriver is not installed, [`Browser::start`] prints
//! `browser tests skipped: <why>` and returns `None` so that the test passes; with
//! `THRUSTLAB_REQUIRE_BROWSER=1` a missing browser is an error instead.

use std::net::{SocketAddr, TcpListener as StdListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow, bail};
use fantoccini::actions::{InputSource, KeyAction, KeyActions};
use fantoccini::elements::Element;
use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::{Value, json};

/// Where the Debian packages `chromium` and `chromium-driver` install the browser.
pub const CHROMIUM: &str = "/usr/bin/chromium";
/// Where the Debian package `chromium-driver` installs the driver.
pub const CHROMEDRIVER: &str = "/usr/bin/chromedriver";

/// The thrustlab server running in this process.
pub struct TestServer {
    /// `http://127.0.0.1:<port>`.
    pub base_url: String,
    /// The bound address.
    pub addr: SocketAddr,
    /// The server's data directory (deleted on drop).
    pub data: tempfile::TempDir,
    task: tokio::task::JoinHandle<()>,
}

impl TestServer {
    /// Starts the server on `127.0.0.1:<free port>` with the virtual rig (propeller `15x8`)
    /// and a fresh data directory. Needs a tokio runtime.
    pub async fn start() -> anyhow::Result<Self> {
        Self::start_with_prop("15x8").await
    }

    /// As [`TestServer::start`] with the virtual rig carrying propeller preset `prop`.
    pub async fn start_with_prop(prop: &str) -> anyhow::Result<Self> {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .context("binding a loopback port for the server")?;
        let addr = listener.local_addr()?;
        let data = tempfile::tempdir().context("creating the server's data directory")?;
        let security = thrustlab::security::SecurityConfig::loopback(addr.port());
        let state = thrustlab::AppState::with_virtual_rig(prop, data.path(), security)
            .context("building the server state")?;
        let app = thrustlab::app(state);
        let task = tokio::spawn(async move {
            let service = app.into_make_service_with_connect_info::<SocketAddr>();
            if let Err(e) = axum::serve(listener, service).await {
                eprintln!("test server stopped: {e}");
            }
        });
        Ok(Self {
            base_url: format!("http://{addr}"),
            addr,
            data,
            task,
        })
    }

    /// The absolute URL of `path` (which starts with `/`).
    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base_url)
    }
}

/// Runs `test` in a fresh headless browser against a fresh [`TestServer`], then closes the
/// browser whatever the outcome. Passes at once where no browser is installed (see
/// [`Browser::start`]).
pub async fn browser_test(
    test: impl AsyncFnOnce(&Browser, &TestServer) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let Some(browser) = Browser::start().await? else {
        return Ok(());
    };
    let server = TestServer::start().await?;
    let result = test(&browser, &server).await;
    browser.finish().await;
    result
}

impl Drop for TestServer {
    fn drop(&mut self) {
        self.task.abort();
    }
}

/// Finds the browser and the driver; the error says what is missing.
pub fn find_browser() -> Result<(PathBuf, PathBuf), String> {
    let chromium = std::env::var_os("THRUSTLAB_CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(CHROMIUM));
    let driver = std::env::var_os("THRUSTLAB_CHROMEDRIVER")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(CHROMEDRIVER));
    for (what, path, package) in [
        ("Chromium", &chromium, "chromium"),
        ("chromedriver", &driver, "chromium-driver"),
    ] {
        if !path.is_file() {
            return Err(format!(
                "{what} not found at {} (install the Debian package `{package}`, e.g. with scripts/setup)",
                path.display()
            ));
        }
    }
    Ok((chromium, driver))
}

fn browser_required() -> bool {
    std::env::var("THRUSTLAB_REQUIRE_BROWSER").is_ok_and(|v| v == "1")
}

fn free_port() -> anyhow::Result<u16> {
    let l = StdListener::bind("127.0.0.1:0").context("finding a free loopback port")?;
    Ok(l.local_addr()?.port())
}

/// Where screenshots go: `<target dir>/screenshots/`.
pub fn screenshot_dir() -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../target"));
    target.join("screenshots")
}

/// A headless Chromium session behind a chromedriver child process.
pub struct Browser {
    /// The WebDriver session.
    pub client: Client,
    driver: Child,
    _profile: tempfile::TempDir,
}

impl Browser {
    /// Starts chromedriver and a headless Chromium with a fresh profile. `Ok(None)` (after
    /// printing `browser tests skipped: <why>`) when they are not installed, unless
    /// `THRUSTLAB_REQUIRE_BROWSER=1`.
    pub async fn start() -> anyhow::Result<Option<Self>> {
        let (chromium, driver_path) = match find_browser() {
            Ok(found) => found,
            Err(why) if browser_required() => {
                bail!("THRUSTLAB_REQUIRE_BROWSER=1 but {why}")
            }
            Err(why) => {
                println!("browser tests skipped: {why}");
                return Ok(None);
            }
        };
        let port = free_port()?;
        let mut cmd = Command::new(&driver_path);
        cmd.arg(format!("--port={port}"))
            .arg("--allowed-ips=127.0.0.1")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null());
        // Own process group, so that dropping the harness also ends the browser it spawned.
        std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
        let mut driver = cmd
            .spawn()
            .with_context(|| format!("starting {}", driver_path.display()))?;
        let ready = wait_for_port(port, Duration::from_secs(15));
        if let Err(e) = ready {
            kill_group(&mut driver);
            return Err(e);
        }
        let profile = tempfile::tempdir().context("creating the Chromium profile directory")?;
        let args = [
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-dev-shm-usage",
            "--window-size=1280,1000",
            &format!("--user-data-dir={}", profile.path().display()),
        ];
        let mut caps = serde_json::Map::new();
        caps.insert("browserName".into(), json!("chrome"));
        caps.insert(
            "goog:chromeOptions".into(),
            json!({"binary": chromium.display().to_string(), "args": args}),
        );
        let client = ClientBuilder::native()
            .capabilities(caps)
            .connect(&format!("http://127.0.0.1:{port}"))
            .await;
        match client {
            Ok(client) => Ok(Some(Self {
                client,
                driver,
                _profile: profile,
            })),
            Err(e) => {
                kill_group(&mut driver);
                Err(anyhow!(
                    "starting a Chromium session through chromedriver: {e}"
                ))
            }
        }
    }

    /// Ends the WebDriver session (closing Chromium) and the driver.
    pub async fn finish(mut self) {
        let client = self.client.clone();
        if let Err(e) = client.close().await {
            eprintln!("closing the browser session: {e}");
        }
        kill_group(&mut self.driver);
    }

    /// Opens `url` and waits until the page's scripts have run (the status bar left its
    /// initial "connecting…" state).
    pub async fn open(&self, url: &str) -> anyhow::Result<()> {
        self.client
            .goto(url)
            .await
            .with_context(|| format!("opening {url}"))?;
        self.wait_js(
            "const s = document.getElementById('rig-status'); return !!s && s.textContent !== 'connecting…';",
            Duration::from_secs(10),
        )
        .await
        .with_context(|| format!("{url}: the page scripts did not start"))
    }

    /// The uncaught script errors the page collected in `window.__errors`.
    pub async fn js_errors(&self) -> anyhow::Result<Vec<String>> {
        let v = self
            .client
            .execute(
                "return window.__errors || ['window.__errors is missing'];",
                vec![],
            )
            .await?;
        Ok(v.as_array()
            .map(|a| {
                a.iter()
                    .map(|e| e.as_str().unwrap_or("?").to_owned())
                    .collect()
            })
            .unwrap_or_default())
    }

    /// The element matching `css`, waiting up to `timeout` for it to appear.
    pub async fn wait_for(&self, css: &str, timeout: Duration) -> anyhow::Result<Element> {
        self.client
            .wait()
            .at_most(timeout)
            .for_element(Locator::Css(css))
            .await
            .with_context(|| format!("waiting {timeout:?} for `{css}`"))
    }

    /// The element matching `css` now.
    pub async fn find(&self, css: &str) -> anyhow::Result<Element> {
        self.client
            .find(Locator::Css(css))
            .await
            .with_context(|| format!("finding `{css}`"))
    }

    /// Clicks the element matching `css`.
    pub async fn click(&self, css: &str) -> anyhow::Result<()> {
        self.find(css)
            .await?
            .click()
            .await
            .with_context(|| format!("clicking `{css}`"))
    }

    /// Replaces the value of the input matching `css` with `value`.
    pub async fn fill(&self, css: &str, value: &str) -> anyhow::Result<()> {
        let e = self.find(css).await?;
        e.clear().await?;
        e.send_keys(value)
            .await
            .with_context(|| format!("typing into `{css}`"))
    }

    /// Selects `value` in the `<select>` matching `css`.
    pub async fn select(&self, css: &str, value: &str) -> anyhow::Result<()> {
        self.find(css)
            .await?
            .select_by_value(value)
            .await
            .with_context(|| format!("selecting `{value}` in `{css}`"))
    }

    /// Text content of the element matching `css`.
    pub async fn text(&self, css: &str) -> anyhow::Result<String> {
        Ok(self.find(css).await?.text().await?)
    }

    /// Polls the script body `js` (which `return`s a boolean) until it is true.
    pub async fn wait_js(&self, js: &str, timeout: Duration) -> anyhow::Result<()> {
        let start = Instant::now();
        loop {
            let v = self.client.execute(js, vec![]).await?;
            if v.as_bool() == Some(true) {
                return Ok(());
            }
            if start.elapsed() > timeout {
                bail!("condition still false after {timeout:?}: {js}");
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    /// Waits until the chart `#id` has `data-points` > 0 and returns that number.
    pub async fn wait_chart(&self, id: &str, timeout: Duration) -> anyhow::Result<u64> {
        let js = format!(
            "const e = document.getElementById('{id}'); return !!e && Number(e.getAttribute('data-points')) > 0;"
        );
        self.wait_js(&js, timeout)
            .await
            .with_context(|| format!("chart #{id} never showed data"))?;
        let n = self
            .find(&format!("#{id}"))
            .await?
            .attr("data-points")
            .await?
            .unwrap_or_default();
        n.parse()
            .with_context(|| format!("#{id} data-points = {n:?}"))
    }

    /// The last plotted point `[x, y]` of series `series` of chart `#chart`.
    pub async fn chart_last(&self, chart: &str, series: &str) -> anyhow::Result<(f64, f64)> {
        let v = self
            .client
            .execute(
                "const c = window.__charts[arguments[0]]; const p = c && c.last(arguments[1]); return p ? [p.x, p.y] : null;",
                vec![json!(chart), json!(series)],
            )
            .await?;
        match (
            v.get(0).and_then(Value::as_f64),
            v.get(1).and_then(Value::as_f64),
        ) {
            (Some(x), Some(y)) => Ok((x, y)),
            _ => bail!("chart #{chart} has no series `{series}` with data: {v}"),
        }
    }

    /// `GET path` from inside the page (same origin, with the page's session cookie) as JSON.
    pub async fn api_get(&self, path: &str) -> anyhow::Result<Value> {
        self.api("GET", path, None).await
    }

    /// An API request from inside the page; the answer's JSON body (errors included).
    pub async fn api(
        &self,
        method: &str,
        path: &str,
        body: Option<Value>,
    ) -> anyhow::Result<Value> {
        let v = self
            .client
            .execute_async(
                r#"const [method, path, body, done] = arguments;
                   const opts = {method, credentials: 'same-origin', headers: {}};
                   if (body !== null) { opts.headers['Content-Type'] = 'application/json'; opts.body = JSON.stringify(body); }
                   fetch(path, opts).then(async r => done({status: r.status, body: await r.json().catch(() => null)}),
                                         e => done({status: 0, body: String(e)}));"#,
                vec![json!(method), json!(path), body.unwrap_or(Value::Null)],
            )
            .await
            .with_context(|| format!("{method} {path} from the page"))?;
        let status = v.get("status").and_then(Value::as_u64).unwrap_or(0);
        if !(200..300).contains(&status) {
            bail!("{method} {path} → {status}: {}", v["body"]);
        }
        Ok(v["body"].clone())
    }

    /// Presses and releases one key (a character or a `fantoccini::key::Key` code).
    pub async fn press(&self, key: char) -> anyhow::Result<()> {
        let keys = KeyActions::new("keyboard".into())
            .then(KeyAction::Down { value: key })
            .then(KeyAction::Up { value: key });
        self.client.perform_actions(keys).await?;
        Ok(())
    }

    /// Arms the rig through the status bar's confirmation dialog and waits for "armed".
    pub async fn arm_via_dialog(&self) -> anyhow::Result<()> {
        self.click("#arm").await?;
        let confirm = self
            .wait_for("#arm-dialog[open] #arm-confirm", Duration::from_secs(5))
            .await?;
        confirm.click().await?;
        self.wait_status("armed", Duration::from_secs(10))
            .await
            .context("the rig did not report armed after confirming the dialog")
    }

    /// On the sweep page (open, the rig armed by it): starts the short sweep the browser
    /// tests share, five steps of the 15×8 from 20 % to 80 % duty, 0.8 s each.
    pub async fn start_short_sweep(&self) -> anyhow::Result<()> {
        self.select("#prop", "15x8").await?;
        for (id, value) in [
            ("#from", "0.2"),
            ("#to", "0.8"),
            ("#count", "5"),
            ("#settle_s", "0.5"),
            ("#measure_s", "0.3"),
        ] {
            self.fill(id, value).await?;
        }
        self.click("#start-sweep").await
    }

    /// Waits until the status bar shows `status` (`armed`, `disarmed`, `CUT OFF`).
    pub async fn wait_status(&self, status: &str, timeout: Duration) -> anyhow::Result<()> {
        let js = format!(
            "return document.getElementById('rig-status').textContent === {};",
            json!(status)
        );
        self.wait_js(&js, timeout).await
    }

    /// Saves a PNG screenshot with the element matching `css` scrolled into view as
    /// `<target>/screenshots/<name>.png`; returns its path.
    pub async fn screenshot_at(&self, name: &str, css: &str) -> anyhow::Result<PathBuf> {
        self.client
            .execute(
                "document.querySelector(arguments[0]).scrollIntoView({block: 'center'});",
                vec![json!(css)],
            )
            .await
            .with_context(|| format!("scrolling to `{css}`"))?;
        self.save_png(name).await
    }

    /// Saves a PNG screenshot of the top of the page as `<target>/screenshots/<name>.png`;
    /// returns its path.
    pub async fn screenshot(&self, name: &str) -> anyhow::Result<PathBuf> {
        self.client
            .execute("window.scrollTo(0, 0);", vec![])
            .await?;
        self.save_png(name).await
    }

    async fn save_png(&self, name: &str) -> anyhow::Result<PathBuf> {
        let png = self.client.screenshot().await?;
        let dir = screenshot_dir();
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = dir.join(format!("{name}.png"));
        std::fs::write(&path, png).with_context(|| format!("writing {}", path.display()))?;
        Ok(path)
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        kill_group(&mut self.driver);
    }
}

/// Ends the driver and everything it started (its own process group), then reaps it.
fn kill_group(child: &mut Child) {
    if let Ok(None) = child.try_wait() {
        if let Ok(pid) = i32::try_from(child.id()) {
            let _ = nix::sys::signal::killpg(
                nix::unistd::Pid::from_raw(pid),
                nix::sys::signal::Signal::SIGTERM,
            );
        }
        let _ = child.wait();
    }
}

fn wait_for_port(port: u16, timeout: Duration) -> anyhow::Result<()> {
    let addr = SocketAddr::from(([127, 0, 0, 1], port));
    let start = Instant::now();
    while start.elapsed() < timeout {
        if TcpStream::connect_timeout(&addr, Duration::from_millis(200)).is_ok() {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    bail!("chromedriver did not listen on port {port} within {timeout:?}")
}
