//! The research page's trials in headless Chromium: a simulated trial
//! under its preset, the created time, score, success and follow-rate
//! columns, the filter, and the CSV export of what is shown.

use serde_json::json;
use tandem_proto::v1;
use tandem_proto::v1::orchestrator_client::OrchestratorClient;

use crate::browser_support::Browser;
use crate::support::{samples, with_platform};
use crate::web::start;

#[test]
fn the_research_page_lists_filters_and_exports_trials() {
    with_platform(|p| async move {
        // A simulated expert started by Ann, run to its end; a manual trial
        // of Bob's, open.
        let (sim, _) = start(
            &p.web,
            json!({"mode": "simulated", "operator": "Ann", "human": "expert", "agent": "planner", "seed": 4}),
        )
        .await;
        let sim = sim["id"].as_str().unwrap().to_owned();
        samples(&p.channel, &sim, true).await;
        let (manual, _) = start(&p.web, json!({"mode": "manual", "operator": "Bob"})).await;
        let manual = manual["id"].as_str().unwrap().to_owned();
        let ended = OrchestratorClient::new(p.channel.clone())
            .get_trial(v1::GetTrialRequest { id: sim.clone() })
            .await
            .unwrap()
            .into_inner();
        let m = ended.metrics.unwrap();

        let b = Browser::start().await;
        b.open(&p.web, "research").await;
        b.until("document.querySelectorAll('#research-trials tbody tr').length === 2")
            .await;
        let cells = |id: &str| {
            format!(
                "[...document.querySelector('#research-trials tr[data-trial-id=\"{id}\"]').cells].map(c => c.textContent)"
            )
        };
        let row = b.eval(&cells(&sim)).await;
        // Trial, created, mode, human, agent, outcome, steps, HA, followed,
        // follow %, score, return, success.
        assert_eq!(row[2], "simulated");
        assert_eq!(
            row[3], "expert",
            "the preset, not the operator who started it: {row}"
        );
        assert_ne!(row[1], "—", "{row}");
        assert_eq!(row[6], m.steps.to_string());
        let follow = if m.ha_interactions == 0 {
            "—".to_owned()
        } else {
            format!(
                "{:.1}",
                100.0 * f64::from(m.aa_followed) / f64::from(m.ha_interactions)
            )
        };
        assert_eq!(row[9], follow.as_str(), "{row}");
        assert_eq!(row[10], m.score.to_string());
        assert_eq!(row[12], if m.success { "yes" } else { "no" });
        let open = b.eval(&cells(&manual)).await;
        assert_eq!(open[3], "Bob");
        assert_eq!(
            open[12], "—",
            "no success figure for a running trial: {open}"
        );

        // The filter keeps the rows with every word.
        b.eval("(() => { const f = document.getElementById('rt-filter'); f.value = 'simulated expert'; f.dispatchEvent(new Event('input')); return true; })()")
            .await;
        assert_eq!(
            b.eval("[...document.querySelectorAll('#research-trials tbody tr')].map(r => r.dataset.trialId)")
                .await,
            json!([sim])
        );

        // Export: the rows shown, every figure in full.
        b.click("rt-export").await;
        let csv = b
            .eval("decodeURIComponent(document.getElementById('rt-download').href.split(',').slice(1).join(','))")
            .await;
        let csv = csv.as_str().unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(
            lines[0],
            "trial,created,mode,human,agent,outcome,steps,ha_interactions,aa_followed,follow_rate,score,return,success,\
             seed,c1,c2,override,override_probability,timing,tick_ms,human_timeout_ms,time_scale,study,block"
        );
        assert_eq!(lines.len(), 2, "{csv}");
        let fields: Vec<&str> = lines[1].split(',').collect();
        assert_eq!(fields[0], sim);
        assert_eq!(fields[3], "expert");
        assert_eq!(fields[10], m.score.to_string());
        assert!(
            (fields[11].parse::<f64>().unwrap() - m.r#return).abs() < 1e-9,
            "{csv}"
        );
        b.screenshot("research-filtered").await;
        b.close().await;
    });
}
