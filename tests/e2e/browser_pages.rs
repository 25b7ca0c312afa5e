//! Issue 31 in headless Chromium, the research page and the lobby: the
//! research page fits the window at 1280×800 and 390×844 with real data in
//! every table (a study's participant, a job's result, the shipped models'
//! metrics, trials of every mode); the jobs form offers each stage's own
//! settings; Roll back is offered only where a version was live before; the
//! filter's mode words mean modes; the CSV holds each trial's conditions
//! and no follow rate for a manual trial; a participant's code is in
//! neither the lobby nor `GET /api/v1/trials`; the lobby's texts are not
//! clipped; the page has an icon. And the play page: Stop asks first and
//! is not the first Tab stop, an idle lockstep trial says that it waits,
//! the sliders keep their arrow keys, the autonomy panel is in view and
//! explained, the lobby's messages do not outlive it, summaries are whole,
//! replays have keys, the hatch of a shadowed cell covers all of it.

use serde_json::{Value, json};

use crate::browser_play::viewport;
use crate::browser_study::{export_csv, open_first_study};
use crate::browser_support::{Browser, stop_trial};
use crate::support::with_platform;
use crate::web::{http, http_full, start};

/// A study with one block, and one participant who has consented and
/// started their first episode; the participant's code and that trial's id.
async fn participant_in_a_trial(web: &str) -> (String, String) {
    let study = json!({
        "name": "pages-1",
        "blocks": [{"name": "alone", "mode": "manual", "seeds": [5]}]
    });
    let (status, body) = http(web, "POST", "/api/v1/studies", Some(study)).await;
    assert_eq!(status, 201, "{body}");
    let path = "/api/v1/studies/pages-1/participants";
    let (status, made) = http(web, "POST", path, Some(json!({"count": 1}))).await;
    assert_eq!(status, 201, "{made}");
    let code = made["participants"][0]["code"].as_str().unwrap().to_owned();
    let base = format!("/api/v1/participants/{code}");
    let (status, body) = http(web, "POST", &format!("{base}/consent"), Some(json!({}))).await;
    assert_eq!(status, 200, "{body}");
    let (status, episode) = http(web, "POST", &format!("{base}/episode"), Some(json!({}))).await;
    assert_eq!(status, 200, "{episode}");
    let trial = episode["trial"]["id"].as_str().unwrap().to_owned();
    (code, trial)
}

/// Whether the page is no wider than the window, and the ids given lie
/// inside it from left to right; JSON with what did not.
const WIDE: &str = "((ids) => {
  const w = window.innerWidth, out = [];
  const wide = document.documentElement.scrollWidth;
  if (wide > w) out.push(`page ${wide} px wide`);
  for (const id of ids) {
    const e = typeof id === 'string' ? document.getElementById(id) : id;
    const r = e.getBoundingClientRect();
    if (r.width === 0 || r.left < 0 || r.right > w) out.push(`${e.id || e.textContent} ${Math.round(r.left)}–${Math.round(r.right)}`);
  }
  return out;
})";

/// The cells of the research trials table's row of trial `id`.
fn cells(id: &str) -> String {
    format!(
        "[...document.querySelector('#research-trials tr[data-trial-id=\"{id}\"]').cells].map(c => c.textContent)"
    )
}

/// The research page's CSV of the rows shown, as records by trial id.
async fn exported(b: &Browser) -> (Vec<String>, Vec<Vec<String>>) {
    b.click("rt-export").await;
    let csv = b
        .eval("decodeURIComponent(document.getElementById('rt-download').href.split(',').slice(1).join(','))")
        .await;
    let mut reader = csv::Reader::from_reader(csv.as_str().unwrap().as_bytes());
    let header = reader
        .headers()
        .unwrap()
        .iter()
        .map(str::to_owned)
        .collect();
    let rows = reader
        .records()
        .map(|r| r.unwrap().iter().map(str::to_owned).collect())
        .collect();
    (header, rows)
}

#[test]
fn the_research_page_fits_the_window_with_real_data_in_every_table() {
    with_platform(|p| async move {
        let web = p.web.clone();
        let (code, study_trial) = participant_in_a_trial(&web).await;
        // A simulated expert run to its end, and an open shared trial under
        // conditions of its own (real time, override, c1 and c2).
        let (sim, _) = start(
            &web,
            json!({"mode": "simulated", "operator": "Ann", "human": "expert", "agent": "planner", "seed": 4}),
        )
        .await;
        let sim = sim["id"].as_str().unwrap().to_owned();
        crate::support::samples(&p.channel, &sim, true).await;
        let (shared, _) = start(
            &web,
            json!({"mode": "shared", "operator": "Cy", "seed": 7, "c1": 5.0, "c2": 15.0,
                   "override_enabled": true, "timing": {"mode": "realtime", "tick_ms": 400}}),
        )
        .await;
        let shared = shared["id"].as_str().unwrap().to_owned();
        // A simulated trial of the shared policy: its agent is `shared:1`.
        let (policy, _) = start(
            &web,
            json!({"mode": "simulated", "operator": "Ann", "human": "medium", "seed": 9}),
        )
        .await;
        assert!(
            policy["agent"].as_str().unwrap().starts_with("shared"),
            "{policy}"
        );

        // The participant's code: not in the trials' listing, which names
        // them by their alias, the alias the research page lists.
        let (status, listed) = http(&web, "GET", "/api/v1/trials", None).await;
        assert_eq!(status, 200);
        assert!(!listed.to_string().contains(&code), "{listed}");
        let theirs = listed["trials"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["id"] == study_trial.as_str())
            .expect("the participant's trial is listed")
            .clone();
        let (_, people) = http(&web, "GET", "/api/v1/studies/pages-1/participants", None).await;
        assert_eq!(theirs["operator"], people["participants"][0]["alias"]);
        assert_eq!(
            (theirs["study"].as_str(), theirs["block"].as_str()),
            (Some("pages-1"), Some("alone"))
        );

        let b = Browser::start().await;
        // Nor in the lobby, as a page shows it.
        b.open(&web, "lobby").await;
        b.until(&format!(
            "document.querySelector('#trial-table tr[data-trial-id=\"{study_trial}\"]')"
        ))
        .await;
        let lobby = b.eval("document.body.innerHTML").await;
        assert!(
            !lobby.as_str().unwrap().contains(&code),
            "the code is in the lobby"
        );

        // A manual trial of Bob's, two keys, then stopped: it ends with
        // human interactions and, as no agent acts, no follow rate.
        b.eval("(document.getElementById('operator').value = 'Bob', true)")
            .await;
        b.click("start-manual").await;
        b.until("document.getElementById('st-conn').textContent === 'playing' && tandem.Play.waiting === 0")
            .await;
        let manual = b
            .eval("document.getElementById('st-trial').dataset.trialId")
            .await
            .as_str()
            .unwrap()
            .to_owned();
        for (step, key) in [
            (0, fantoccini::key::Key::Right),
            (1, fantoccini::key::Key::Left),
        ] {
            b.until(&format!("tandem.Play.waiting === {step}")).await;
            b.press(key).await;
        }
        b.until("tandem.Play.waiting === 2").await;
        stop_trial(&b).await;

        // The jobs form: Stage IV's own settings, then a short Stage IV job
        // started with it, whose result fills the jobs table.
        b.open(&web, "research").await;
        b.eval("(() => { const s = document.getElementById('job-stage'); s.value = 'eval'; s.dispatchEvent(new Event('change')); return true; })()")
            .await;
        let settings = b.eval("document.getElementById('job-config').value").await;
        let settings: Value = serde_json::from_str(settings.as_str().unwrap()).unwrap();
        assert!(
            settings.get("steps").is_none() && settings.get("tests").is_some(),
            "{settings}"
        );
        b.eval("(document.getElementById('job-config').value = '{\"tests\": 1, \"humans\": [\"expert\"], \"record\": false}', true)")
            .await;
        b.click("job-form-start").await;
        b.until("[...document.querySelectorAll('#job-table tbody tr')].some(r => r.cells[2].textContent === 'succeeded')")
            .await;
        b.click("jobs-refresh").await;
        b.until("document.querySelectorAll('#job-table td.result li').length > 1")
            .await;
        b.until("document.querySelectorAll('#research-trials tbody tr').length >= 5")
            .await;
        b.until("document.querySelectorAll('#model-table tbody tr').length > 0")
            .await;

        // Every table has rows; the page fits 1280×800 and 390×844, with its
        // buttons in reach and the trials table wider than its id column.
        b.click("studies-refresh").await;
        open_first_study(&b, 1).await;
        for (w, h) in [(1280, 800), (390, 844)] {
            viewport(&b, w, h).await;
            let out = b
                .eval(&format!(
                    "{WIDE}(['job-form-start', 'rt-export', 'study-links', 'study-export', document.querySelector('#study-table tbody tr button')])"
                ))
                .await;
            assert_eq!(out, json!([]), "{w}×{h}");
            b.screenshot(&format!("research-{w}x{h}")).await;
        }
        viewport(&b, 1280, 800).await;
        let shown = b
            .eval("(() => { const wrap = document.querySelector('#research-trials').parentElement.getBoundingClientRect(); return [...document.querySelector('#research-trials thead tr').cells].filter(c => c.getBoundingClientRect().right <= wrap.right).length; })()")
            .await;
        assert!(
            shown.as_i64().unwrap() >= 8,
            "columns in view at 1280: {shown}"
        );

        // Models: their metrics a line each; Roll back only where the
        // registry has a version to return to (the shipped ones have none).
        let (_, models) = http(&web, "GET", "/api/v1/models", None).await;
        let models = models["models"].as_array().unwrap().clone();
        for m in &models {
            let version = format!("{}:{}", m["name"].as_str().unwrap(), m["version"]);
            let row =
                format!("document.querySelector('#model-table tr[data-version=\"{version}\"]')");
            let lines = b
                .eval(&format!("{row}.querySelectorAll('td.metrics li').length"))
                .await;
            let metrics = m["metrics"].as_object().unwrap().len().max(1);
            assert_eq!(lines, json!(metrics), "{version}");
            let rollback = b
                .eval(&format!("[...{row}.querySelectorAll('button')].some(x => x.textContent.startsWith('Roll back'))"))
                .await;
            assert_eq!(
                rollback,
                json!(!m["rollback_to"].is_null()),
                "{version}: {m}"
            );
        }
        assert!(
            models
                .iter()
                .any(|m| m["live"] == true && m["rollback_to"].is_null())
        );

        // The filter's "shared" means shared trials, not a simulated trial
        // whose agent is a shared policy.
        b.eval("(() => { const f = document.getElementById('rt-filter'); f.value = 'shared'; f.dispatchEvent(new Event('input')); return true; })()")
            .await;
        let modes = b
            .eval("[...document.querySelectorAll('#research-trials tbody tr')].map(r => r.cells[2].textContent)")
            .await;
        assert_eq!(modes, json!(["shared"]), "{modes}");

        // The CSV: every trial with its conditions; no follow rate for the
        // manual trial, which counted interactions.
        b.eval("(() => { const f = document.getElementById('rt-filter'); f.value = ''; f.dispatchEvent(new Event('input')); return true; })()")
            .await;
        let (header, rows) = exported(&b).await;
        let col = |name: &str| {
            header
                .iter()
                .position(|h| h == name)
                .unwrap_or_else(|| panic!("no {name} in {header:?}"))
        };
        let row_of = |id: &str| {
            rows.iter()
                .find(|r| r[0] == id)
                .unwrap_or_else(|| panic!("no row of {id}"))
        };
        let s = row_of(&shared);
        assert_eq!(
            [
                &s[col("seed")],
                &s[col("c1")],
                &s[col("c2")],
                &s[col("override")],
                &s[col("timing")],
                &s[col("tick_ms")]
            ],
            ["7", "5", "15", "true", "realtime", "400"]
        );
        let m = row_of(&manual);
        assert_ne!(m[col("ha_interactions")], "0", "{m:?}");
        assert_eq!(m[col("follow_rate")], "", "{m:?}");
        assert_eq!(m[col("timing")], "lockstep");
        assert_eq!(row_of(&sim)[col("seed")], "4");
        let st = row_of(&study_trial);
        assert_eq!(
            (st[col("study")].as_str(), st[col("block")].as_str()),
            ("pages-1", "alone")
        );
        assert!(!st.iter().any(|v| v.contains(&code)));
        let row = b.eval(&cells(&manual)).await;
        assert_eq!(row[9], "—", "the page's follow % of a manual trial: {row}");

        // The page's icon is served.
        let icon = b
            .eval("document.querySelector('link[rel=icon]').getAttribute('href')")
            .await;
        let (status, headers, _) = http_full(&web, "GET", icon.as_str().unwrap(), &[], None).await;
        assert_eq!(status, 200);
        assert_eq!(headers.get("content-type").unwrap(), "image/svg+xml");
        b.close().await;
    });
}

/// For each element the selector matches, what of its text it cuts off:
/// a box whose content is wider or taller than the box, or a child that
/// lies outside it.
const CLIPPED: &str = "((selector) => [...document.querySelectorAll(selector)].flatMap((e) => {
  const r = e.getBoundingClientRect(), out = [];
  if (e.scrollWidth > e.clientWidth + 1 || e.scrollHeight > e.clientHeight + 1) out.push(`${e.id || e.textContent.trim().slice(0, 30)}: ${e.scrollWidth}×${e.scrollHeight} in ${e.clientWidth}×${e.clientHeight}`);
  for (const c of e.children) {
    const k = c.getBoundingClientRect();
    if (k.bottom > r.bottom + 1 || k.right > r.right + 1) out.push(`${e.id}: ${c.textContent.slice(0, 30)} out`);
  }
  return out;
}))";

/// How much narrower a select is than its longest option's text (with room
/// for its arrow), in px; positive means the option is cut.
const SELECT_SHORT: &str = "((id) => {
  const s = document.getElementById(id), style = getComputedStyle(s);
  const ctx = document.createElement('canvas').getContext('2d');
  ctx.font = `${style.fontWeight} ${style.fontSize} ${style.fontFamily}`;
  const text = Math.max(...[...s.options].map((o) => ctx.measureText(o.textContent).width));
  return Math.ceil(text + 28 - s.clientWidth);
})";

#[test]
fn the_lobby_shows_its_texts_whole_at_desktop_and_phone_sizes() {
    with_platform(|p| async move {
        let b = Browser::start().await;
        b.open(&p.web, "lobby").await;
        b.eval("(document.querySelector('details.options').open = true)")
            .await;
        for (w, h) in [(1280, 800), (390, 844)] {
            viewport(&b, w, h).await;
            let cut = b.eval(&format!("{CLIPPED}('button.mode')")).await;
            assert_eq!(cut, json!([]), "{w}×{h}");
            for select in ["opt-timing", "opt-pace", "opt-human", "opt-override"] {
                let short = b.eval(&format!("{SELECT_SHORT}('{select}')")).await;
                assert!(
                    short.as_i64().unwrap() <= 0,
                    "{w}×{h}: {select} cuts {short} px"
                );
            }
            b.screenshot(&format!("lobby-{w}x{h}")).await;
        }
        b.close().await;
    });
}

/// Whether the element lies in the window without scrolling.
fn in_view(id: &str) -> String {
    format!(
        "(() => {{ const r = document.getElementById('{id}').getBoundingClientRect(); return r.height > 0 && r.top >= 0 && r.bottom <= window.innerHeight; }})()"
    )
}

#[test]
fn the_play_page_asks_before_it_stops_says_when_it_waits_and_leaves_the_slider_its_keys() {
    with_platform(|p| async move {
        let web = p.web.clone();
        let b = Browser::start().await;
        viewport(&b, 1280, 800).await;
        // No name: the lobby says one is needed; with one, the trial starts
        // and that message is gone.
        b.open(&web, "lobby").await;
        b.eval("(document.getElementById('operator').value = '', true)")
            .await;
        b.click("start-shared").await;
        b.until("document.getElementById('toast').classList.contains('show')")
            .await;
        b.eval("(document.getElementById('operator').value = 'Di', true)")
            .await;
        b.click("start-shared").await;
        b.until("document.getElementById('st-conn').textContent === 'playing' && tandem.Play.waiting === 0")
            .await;
        assert_eq!(
            b.eval("document.getElementById('toast').classList.contains('show')")
                .await,
            false,
            "the lobby's message stays over the play page"
        );
        let id = b
            .eval("document.getElementById('st-trial').dataset.trialId")
            .await
            .as_str()
            .unwrap()
            .to_owned();

        // The grid is the play view's first Tab stop, before Stop.
        let order = b
            .eval("[...document.querySelectorAll('#view-play button, #view-play input, #view-play select, #view-play [tabindex]')].filter(e => e.offsetParent !== null && e.tabIndex >= 0).map(e => e.id)")
            .await;
        assert_eq!(order[0], "grid", "{order}");

        // The default human timeout is 0: the trial waits, and the page says
        // so and counts the wait; the agent's move is what space makes.
        assert!(b.text("suggest-text").await.contains("waits for your key"));
        let waited = b
            .until("(/^your move · (\\d+) s$/.exec(document.getElementById('st-timer').textContent) || [])[1]")
            .await;
        let first: u32 = waited.as_str().unwrap().parse().unwrap();
        b.until(&format!(
            "Number((/(\\d+) s$/.exec(document.getElementById('st-timer').textContent) || [])[1]) > {first}"
        ))
        .await;

        // The autonomy panel is in view with its explanation; a slider
        // tabbed to moves with the arrows, and the arm stays; ticking
        // override shows its probability before Apply.
        assert_eq!(b.eval(&in_view("panel-assist")).await, true);
        assert!(b.text("assist-help").await.contains("c2"));
        b.eval("(document.getElementById('as-c1').focus(), true)")
            .await;
        let before = b.eval("document.getElementById('as-c1').value").await;
        b.press(fantoccini::key::Key::Right).await;
        b.until(&format!(
            "document.getElementById('as-c1').value !== '{}'",
            before.as_str().unwrap()
        ))
        .await;
        assert_eq!(
            b.eval("tandem.Play.acted").await,
            json!(null),
            "the arrow sent an action"
        );
        assert_eq!(
            b.eval("document.getElementById('grid').dataset.ee").await,
            "0,0"
        );
        b.eval("(document.getElementById('as-ov').click(), true)")
            .await;
        assert_eq!(b.text("as-p").await, "0.80");

        // Stop asks first: Escape keeps playing, the trial runs on.
        b.click("st-stop").await;
        b.until("!document.getElementById('stop-ask').hidden").await;
        assert_eq!(b.eval("document.activeElement.id").await, "stop-no");
        b.press(fantoccini::key::Key::Escape).await;
        b.until("document.getElementById('stop-ask').hidden").await;
        let (_, running) = http(&web, "GET", &format!("/api/v1/trials/{id}"), None).await;
        assert_ne!(running["state"], "ended", "{running}");
        assert_eq!(
            b.eval("document.getElementById('summary').hidden").await,
            true
        );
        // Then yes: the trial ends, terminated.
        stop_trial(&b).await;
        assert_eq!(b.text("sum-outcome").await, "terminated");
        let cut = b.eval(&format!("{CLIPPED}('#summary-dialog td')")).await;
        assert_eq!(cut, json!([]));

        // A manual trial's summary says whole that no agent acted.
        b.click("sum-lobby").await;
        b.until("!document.getElementById('view-lobby').hidden")
            .await;
        b.click("start-manual").await;
        b.until("document.getElementById('st-conn').textContent === 'playing' && tandem.Play.waiting === 0")
            .await;
        stop_trial(&b).await;
        assert!(b.text("sum-aa").await.contains("no agent"));
        let cut = b.eval(&format!("{CLIPPED}('#summary-dialog td')")).await;
        assert_eq!(cut, json!([]));

        // A watched autonomous trial: space pauses its replay, the arrows
        // step it, Home goes to the start.
        b.click("sum-lobby").await;
        b.until("!document.getElementById('view-lobby').hidden")
            .await;
        b.click("start-autonomous").await;
        b.until("tandem.Play.role === 'watcher' && tandem.Play.replay.shown >= 2")
            .await;
        b.eval("(document.activeElement && document.activeElement.blur(), true)")
            .await;
        b.press(' ').await;
        b.until("tandem.Play.replay.paused && document.getElementById('rp-play').textContent === 'Play'")
            .await;
        let at = b.eval("tandem.Play.replay.shown").await.as_i64().unwrap();
        b.press(fantoccini::key::Key::Left).await;
        b.until(&format!("tandem.Play.replay.shown === {}", at - 1))
            .await;
        b.press(fantoccini::key::Key::Right).await;
        b.until(&format!("tandem.Play.replay.shown === {at}")).await;
        b.press(fantoccini::key::Key::Home).await;
        b.until("tandem.Play.replay.shown === 0").await;
        b.close().await;
    });
}

/// The grid's hatch covers the whole of a shadowed cell: in each corner of
/// the outer ring's cell (where the cell is widest) there are hatch lines.
#[test]
fn a_shadowed_cells_hatch_covers_the_whole_cell() {
    with_platform(|p| async move {
        let b = Browser::start().await;
        b.open(&p.web, "lobby").await;
        let corners = b
            .eval("(() => {
  const G = tandem.Grid, trial = { n_c: 8, n_r: 3, p_max: 4 };
  const canvas = document.createElement('canvas');
  canvas.style.width = '468px';
  document.body.appendChild(canvas);
  const frame = { cells: Array(24).fill('shadowed'), trees: Array(24).fill(0), sector: 0, ring: 0, payload: 0 };
  frame.cells[0] = 'storage';
  G.draw(canvas, trial, frame, null, null, null);
  const ctx = canvas.getContext('2d'), dpr = canvas.width / 468;
  const g = G.geometry(468, trial), s = 4, r = 2;
  // Points 8 px inside each corner of cell (4, 2), in CSS px.
  const at = (rad, a) => [g.c + rad * Math.cos(a), g.c + rad * Math.sin(a)];
  const a = g.angle(s), inner = g.r0 + r * g.ring + 8, outer = g.r0 + (r + 1) * g.ring - 8;
  const da = (rad) => g.step / 2 - 8 / rad;
  const points = [at(inner, a - da(inner)), at(inner, a + da(inner)), at(outer, a - da(outer)), at(outer, a + da(outer))];
  const ink = (x, y) => { const d = ctx.getImageData(Math.round((x - 5) * dpr), Math.round((y - 5) * dpr), Math.round(10 * dpr), Math.round(10 * dpr)).data;
    let n = 0; for (let i = 0; i < d.length; i += 4) if (d[i] + d[i + 1] + d[i + 2] < 3 * 160) n++; return n; };
  const out = points.map(([x, y]) => ink(x, y));
  canvas.remove();
  return out;
})()")
            .await;
        for (i, n) in corners.as_array().unwrap().iter().enumerate() {
            assert!(
                n.as_i64().unwrap() > 0,
                "corner {i} has no hatch: {corners}"
            );
        }
        b.close().await;
    });
}

/// The research page follows a running study live: where each participant
/// is, for how long, and whether they are in their trial, with what changed
/// said as it happens (a participant who comes back to their trial, and
/// leaves it); a click watches their trial; the export records the page
/// that left and the one that came back.
#[test]
fn the_research_page_follows_a_study_live() {
    with_platform(|p| async move {
        let web = p.web.clone();
        let (code, trial) = participant_in_a_trial(&web).await;
        let b = Browser::start().await;
        b.open(&web, "research").await;
        open_first_study(&b, 1).await;
        let row = format!("document.querySelector('#participant-table tr[data-code=\"{code}\"]')");
        // Started and not joined: away from their trial.
        b.until(&format!(
            "{row} && {row}.cells[8].classList.contains('away')"
        ))
        .await;
        let cells = b
            .eval(&format!("[...{row}.cells].map(c => c.textContent)"))
            .await;
        assert_eq!(cells[3], "block", "{cells}");
        assert_eq!(cells[4], "alone", "{cells}");
        assert!(
            cells[7].as_str().unwrap().contains(':'),
            "time since consent as m:ss: {cells}"
        );
        let research = b.client.window().await.unwrap();

        // The participant opens their link in another tab and resumes.
        let theirs = b.client.new_window(true).await.unwrap().handle;
        b.client.switch_to_window(theirs.clone()).await.unwrap();
        b.client
            .goto(&format!("http://{web}/p/{code}"))
            .await
            .unwrap();
        b.until("window.tandemStudy && tandemStudy.stage === 'block'")
            .await;
        b.click("sy-start").await;
        b.until("document.getElementById('st-conn').textContent === 'playing'")
            .await;
        b.screenshot("participant-view").await;
        b.client.switch_to_window(research.clone()).await.unwrap();
        b.until(&format!("{row}.cells[8].classList.contains('playing')"))
            .await;
        b.until("document.getElementById('study-live-log').textContent.includes('came back')")
            .await;

        // They close the tab: the live view says they left.
        b.client.switch_to_window(theirs).await.unwrap();
        crate::browser_study::leave(&b).await;
        b.client.switch_to_window(research.clone()).await.unwrap();
        b.until(&format!("{row}.cells[8].classList.contains('away')"))
            .await;
        b.until(
            "document.getElementById('study-live-log').textContent.includes('left their trial')",
        )
        .await;
        assert!(
            !b.text("study-live-log").await.contains(&code),
            "the live log names the code"
        );

        // They open their link again and take the trial up where it was.
        let again = b.client.new_window(true).await.unwrap().handle;
        b.client.switch_to_window(again).await.unwrap();
        b.client
            .goto(&format!("http://{web}/p/{code}"))
            .await
            .unwrap();
        b.until("window.tandemStudy && tandemStudy.stage === 'block'")
            .await;
        b.click("sy-start").await;
        b.until("document.getElementById('st-conn').textContent === 'playing'")
            .await;
        b.client.switch_to_window(research.clone()).await.unwrap();
        b.until(&format!("{row}.cells[8].classList.contains('playing')"))
            .await;
        b.screenshot("live-view").await;

        // The export says so: the trial's start, the page that left, the
        // page that came back.
        let dir = tempfile::TempDir::new().unwrap();
        let out = dir.path().join("export");
        export_csv(&p.addr, "pages-1", &out).await;
        let mut events = csv::Reader::from_path(out.join("events.csv")).unwrap();
        let header = events.headers().unwrap().clone();
        let (event, trial_col) = (
            header.iter().position(|h| h == "event").unwrap(),
            header.iter().position(|h| h == "trial_id").unwrap(),
        );
        let rows: Vec<(String, String)> = events
            .records()
            .map(|r| {
                let r = r.unwrap();
                (r[event].to_owned(), r[trial_col].to_owned())
            })
            .collect();
        let of_trial: Vec<&str> = rows
            .iter()
            .filter(|(_, t)| *t == trial)
            .map(|(e, _)| e.as_str())
            .collect();
        assert_eq!(
            of_trial,
            ["trial_started", "disconnected", "resumed"],
            "{rows:?}"
        );

        // A click watches their trial.
        b.eval(&format!(
            "({row}.cells[8].querySelector('button').click(), true)"
        ))
        .await;
        b.until(&format!(
            "tandem.Play.role === 'watcher' && document.getElementById('st-trial').dataset.trialId === '{trial}'"
        ))
        .await;
        b.close().await;
    });
}
